"""Resonances take the analytic limit; more modes converge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver import MovingLoad, Scenario, Subsystem, simulate
from tests.solver.scenarios import BEAM


def _omega1() -> float:
    return (math.pi / BEAM.length) ** 2 * math.sqrt(
        BEAM.youngs_modulus * BEAM.second_moment_of_area / BEAM.mass_per_length
    )


def _peaks(scn: Scenario, method: str = "auto") -> np.ndarray:
    res = simulate(scn, method=method)  # type: ignore[arg-type]
    p = res.subsystems[0].peaks
    vals = [res.beam.midspan_deflection.value] + [
        getattr(p, k).value
        for k in ("displacement", "velocity", "acceleration", "relative_displacement")
    ]
    return np.array(vals)


def beam_resonance(model: str, scale: float = 1.0) -> Scenario:
    """Undamped beam; the load's first forcing frequency equals the first loaded mode's."""
    mass = 40.0
    ratio = mass / BEAM.total_mass if model == "linear_inertia" else 0.0
    speed = scale * _omega1() * BEAM.length / (math.pi * math.sqrt(1.0 + ratio))
    return Scenario(
        beam=BEAM,
        loads=[MovingLoad(mass=mass, speed=speed)],
        load_model=model,  # type: ignore[arg-type]
        subsystems=[Subsystem(mass=3.0, stiffness=3000.0, damping=4.0, position=6.0)],
        duration=3.0,
        modes=4,
    )


@pytest.mark.parametrize("model", ["moving_force", "linear_inertia"])
def test_beam_resonance_is_the_limit(model: str) -> None:
    exact = _peaks(beam_resonance(model))
    assert np.isfinite(exact).all()
    for eps in (1e-9, 1e-7, 1e-5):
        near = 0.5 * (
            _peaks(beam_resonance(model, 1 + eps)) + _peaks(beam_resonance(model, 1 - eps))
        )
        np.testing.assert_allclose(exact, near, rtol=max(10 * eps, 1e-9))
    np.testing.assert_allclose(exact, _peaks(beam_resonance(model), "time_integration"), rtol=1e-6)


def subsystem_resonance(scale: float = 1.0) -> Scenario:
    """Undamped subsystem tuned to the free vibration of the undamped beam after exit."""
    return Scenario(
        beam=BEAM,
        loads=[MovingLoad(mass=40.0, speed=5.0)],
        load_model="linear_inertia",
        subsystems=[
            Subsystem(mass=3.0, stiffness=3.0 * (scale * _omega1()) ** 2, damping=0.0, position=6.0)
        ],
        duration=8.0,
        modes=4,
    )


def test_subsystem_resonance_is_the_limit() -> None:
    exact = _peaks(subsystem_resonance())
    assert np.isfinite(exact).all()
    for eps in (1e-9, 1e-7):
        near = 0.5 * (_peaks(subsystem_resonance(1 + eps)) + _peaks(subsystem_resonance(1 - eps)))
        np.testing.assert_allclose(exact, near, rtol=max(10 * eps, 1e-9))
    np.testing.assert_allclose(exact, _peaks(subsystem_resonance(), "time_integration"), rtol=1e-6)


def test_convergence_in_modes() -> None:
    base = beam_resonance("linear_inertia", 0.37)
    values = [
        simulate(base.model_copy(update={"modes": n})).beam.midspan_deflection.value
        for n in (5, 10, 20, 40, 80)
    ]
    diffs = np.abs(np.diff(values)) / values[-1]
    assert (diffs[1:] < diffs[:-1]).all(), diffs
    assert diffs[-1] < 1e-6


def critically_damped(scale: float = 1.0) -> Scenario:
    """A subsystem at exactly critical damping: its state matrix is defective."""
    k, m = 3000.0, 3.0
    return Scenario(
        beam=BEAM.model_copy(update={"damping_ratio": 0.03}),
        loads=[MovingLoad(mass=40.0, speed=5.0)],
        load_model="linear_inertia",  # the closed form's case
        subsystems=[
            Subsystem(mass=m, stiffness=k, damping=scale * 2 * math.sqrt(k * m), position=6.0)
        ],
        duration=4.0,
        modes=4,
    )


def test_critical_damping_takes_the_collocation_path() -> None:
    """A defective state matrix has no eigenbasis: the collocation (which needs none) runs."""
    res = simulate(critically_damped())
    assert res.solver.method == "collocation"
    near = _peaks(critically_damped(1 + 1e-6))
    np.testing.assert_allclose(_peaks(critically_damped()), near, rtol=1e-5)
    with pytest.raises(ValueError, match="repeated modes"):
        simulate(critically_damped(), method="closed_form")
