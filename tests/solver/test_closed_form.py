"""The closed form against our own time integration of the same equations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from solver import QUANTITIES, simulate
from solver.models import Scenario
from tests.solver.scenarios import case

#: Relative agreement of every peak between the two paths.
RTOL = 1e-6

CASES = [
    pytest.param(*c, id="-".join(map(str, c)))
    for c in itertools.product(
        ["moving_force", "linear_inertia"],
        [0.0, 0.03],
        [1, 3],
        ["fixed", "riding"],
        [False, True],
        ["one_way", "two_way"],
    )
    if not (c[3] == "riding" and c[5] == "two_way")
]


def peak_values(res: object, scn: Scenario) -> dict[str, float]:
    out = {"midspan": res.beam.midspan_deflection.value}  # type: ignore[attr-defined]
    for name in QUANTITIES:
        pk = getattr(res.subsystems[0].peaks, name)  # type: ignore[attr-defined]
        if pk is not None:
            out[name] = pk.value
    return out


@pytest.mark.parametrize(("model", "zeta", "loads", "mount", "absorber", "coupling"), CASES)
def test_against_time_integration(
    model: str, zeta: float, loads: int, mount: str, absorber: bool, coupling: str
) -> None:
    scn = case(model, zeta, loads, mount, absorber, coupling)
    fast = simulate(scn)
    ref = simulate(scn, method="time_integration")
    assert fast.solver.method == "closed_form"
    assert ref.solver.method == "time_integration"
    got, want = peak_values(fast, scn), peak_values(ref, scn)
    assert got.keys() == want.keys()
    for name in want:
        assert got[name] == pytest.approx(want[name], rel=RTOL), name


@pytest.mark.parametrize("mount", ["fixed", "riding"])
def test_series_against_time_integration(mount: str) -> None:
    scn = case("linear_inertia", 0.03, 3, mount, True, "one_way")
    fast = simulate(scn, samples=301)
    ref = simulate(scn, samples=301, method="time_integration")
    assert fast.series is not None and ref.series is not None
    np.testing.assert_allclose(fast.series.time, ref.series.time, rtol=0, atol=0)
    a = np.asarray(fast.series.subsystems[0].acceleration)
    b = np.asarray(ref.series.subsystems[0].acceleration)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-7 * np.abs(b).max())
