"""The solver against published values and closed forms (sources in tests/data)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from solver import MovingLoad, Scenario, Subsystem, simulate
from tests.conftest import example
from tests.solver.scenarios import BEAM


def test_table2_natural_frequencies(references: dict[str, Any]) -> None:
    ref = references["table2_natural_frequencies"]
    res = simulate(example("table2_beam"))
    got = np.round(res.beam.natural_frequencies[:3], ref["decimals"])
    np.testing.assert_array_equal(got, ref["hz"])


def test_fig9_midspan_peak(references: dict[str, Any]) -> None:
    ref = references["fig9_midspan_peak"]
    res = simulate(example("parametric_10m"))
    assert res.beam.midspan_deflection.value == pytest.approx(ref["value"], rel=ref["rtol"])
    # the peak occurs with the load near midspan: 10 m at 4 m/s
    assert res.beam.midspan_deflection.time == pytest.approx(2.5, abs=0.1)


def fryba_scenario(alpha: float, modes: int) -> Scenario:
    """Undamped beam, one constant force at speed ``v = alpha omega_1 l / pi``."""
    beam = BEAM
    omega1 = (np.pi / beam.length) ** 2 * np.sqrt(
        beam.youngs_modulus * beam.second_moment_of_area / beam.mass_per_length
    )
    speed = alpha * omega1 * beam.length / np.pi
    return Scenario(
        beam=beam,
        loads=[MovingLoad(mass=100.0, speed=speed)],
        load_model="moving_force",
        subsystems=[Subsystem(mass=1.0, stiffness=1e4, damping=1.0, position=5.0)],
        modes=modes,
    )


def test_fryba_dynamic_amplification(references: dict[str, Any]) -> None:
    ref = references["fryba_moving_force"]
    scn = fryba_scenario(ref["alpha"], ref["modes"])
    b = scn.beam
    static = (
        scn.loads[0].mass
        * scn.gravity
        * b.length**3
        / (48 * b.youngs_modulus * b.second_moment_of_area)
    )
    daf = simulate(scn).beam.midspan_deflection.value / static
    assert daf == pytest.approx(ref["daf"], rel=ref["rtol"])


def test_stanisic_hardin_closed_form() -> None:
    """Paper Eq. 11 and 13: undamped linear-inertia response to one load, term by term."""
    scn = example("parametric_10m")
    n = 500
    res = simulate(scn, samples=n)
    assert res.series is not None
    b, ld = scn.beam, scn.loads[0]
    t = np.asarray(res.series.time)
    m = np.arange(1, scn.modes + 1)[:, None]
    ratio = ld.mass / b.total_mass
    omega = (m * np.pi / b.length) ** 2 * np.sqrt(
        b.youngs_modulus * b.second_moment_of_area / b.mass_per_length
    )
    w = omega / np.sqrt(1 + ratio)
    big = m * np.pi * ld.speed / b.length
    amp = 2 * ld.mass * scn.gravity / (b.total_mass * (1 + ratio) * (w**2 - big**2))
    q = amp * (np.sin(big * t) - big / w * np.sin(w * t))
    u = (np.sin(m * np.pi / 2) * q).sum(axis=0)
    got = np.asarray(res.series.midspan_deflection)
    np.testing.assert_allclose(got, u, rtol=0, atol=1e-10 * np.abs(u).max())
