"""Seeded random scenarios: the closed form against time integration, every peak 1e-6.

Covers what the parametrised table does not combine: several subsystems at once, mounts on
the supports, zero damping of subsystem or absorber, windows shorter or longer than the
transits, flexible and stiff beams.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from solver import QUANTITIES, Scenario, SimulationResult, simulate

SEEDS = range(8)


def random_subsystems(rng: np.random.Generator, length: float, loads: int) -> list[dict[str, Any]]:
    """One or two subsystems: fixed (on a support or the span) or riding, with or without an
    absorber, each damping zero or not."""
    subs = []
    for _ in range(rng.integers(1, 3)):
        sub: dict[str, Any] = {
            "mass": rng.uniform(0.5, 20),
            "stiffness": rng.uniform(100, 2e4),
            "damping": float(rng.choice([0.0, rng.uniform(0, 50)])),
        }
        if rng.random() < 0.5:
            sub["position"] = float(rng.choice([0.0, length, rng.uniform(0, length)]))
        else:
            sub["on_load"] = int(rng.integers(0, loads))
        if rng.random() < 0.6:
            sub["absorber"] = {
                "mass": rng.uniform(0.1, 5),
                "stiffness": rng.uniform(10, 5e3),
                "damping": float(rng.choice([0.0, rng.uniform(0, 100)])),
            }
        subs.append(sub)
    return subs


def random_beam(rng: np.random.Generator, length: float) -> dict[str, Any]:
    """A steel beam of `length` (m), flexible or stiff, damped or not."""
    return {
        "length": length,
        "youngs_modulus": 2.1e11,
        "second_moment_of_area": rng.uniform(1e-7, 1e-5),
        "cross_section_area": 2e-3,
        "density": 7850.0,
        "damping_ratio": float(rng.choice([0.0, 0.02])),
    }


def assert_same_peaks(fast: SimulationResult, ref: SimulationResult, floor: float) -> None:
    """Every peak of `fast` within 1e-6 of `ref`'s, or within `floor` (absolute) of it."""
    assert fast.beam.midspan_deflection.value == pytest.approx(
        ref.beam.midspan_deflection.value, rel=1e-6, abs=floor
    )
    for a, b in zip(fast.subsystems, ref.subsystems, strict=True):
        for q in QUANTITIES:
            pa, pb = getattr(a.peaks, q), getattr(b.peaks, q)
            if pb is not None:
                assert pa.value == pytest.approx(pb.value, rel=1e-6, abs=floor), q


def random_scenario(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    length = rng.uniform(5, 30)
    loads = [
        {"mass": rng.uniform(10, 500), "speed": rng.uniform(1, 15), "entry_time": rng.uniform(0, 2)}
        for _ in range(rng.integers(1, 4))
    ]
    subs = random_subsystems(rng, length, len(loads))
    last = max(ld["entry_time"] + length / ld["speed"] for ld in loads)
    return Scenario.model_validate(
        {
            "beam": random_beam(rng, length),
            "loads": loads,
            "subsystems": subs,
            "load_model": str(rng.choice(["moving_force", "linear_inertia"])),
            "modes": 3,
            "duration": float(
                last * rng.choice([0.5, 1.0]) + rng.choice([0.0, rng.uniform(0.5, 3)])
            ),
        }
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_random_scenario(seed: int) -> None:
    scn = random_scenario(seed)
    fast, ref = simulate(scn), simulate(scn, method="time_integration")
    assert fast.solver.method == "closed_form"
    assert_same_peaks(fast, ref, 1e-15)
