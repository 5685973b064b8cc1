"""Batched design evaluation against one full-accuracy simulation per design."""

from __future__ import annotations

import numpy as np
import pytest

from solver import QUANTITIES, Absorber, Scenario, batch, simulate
from solver.batch import batch_peaks
from tests.conftest import example
from tests.solver.scenarios import case

#: Documented accuracy of the batched peaks.
RTOL = 1e-4


def _designs(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = np.log([0.5, 20.0, 0.05]), np.log([5.0, 2e4, 200.0])
    return np.exp(rng.uniform(lo, hi, size=(n, 3)))


def _simulated(scn: Scenario, design: np.ndarray, j: int = 0) -> dict[str, float]:
    subs = list(scn.subsystems)
    m, k, c = design
    subs[j] = subs[j].model_copy(update={"absorber": Absorber(mass=m, stiffness=k, damping=c)})
    res = simulate(scn.model_copy(update={"subsystems": subs}))
    return {q: getattr(res.subsystems[j].peaks, q).value for q in QUANTITIES}


@pytest.mark.parametrize(
    "scn",
    [
        pytest.param(example("parametric_5m"), id="paper-5m"),
        pytest.param(case("linear_inertia", 0.03, 3, "riding", True, "one_way"), id="riding-3"),
        pytest.param(case("moving_force", 0.0, 1, "fixed", True, "one_way"), id="undamped"),
    ],
)
def test_batch_matches_simulate(scn: Scenario) -> None:
    designs = _designs(24)
    got = batch_peaks(scn, designs)
    assert set(got) == set(QUANTITIES)
    for i, d in enumerate(designs):
        want = _simulated(scn, d)
        for q in QUANTITIES:
            assert got[q][i] == pytest.approx(want[q], rel=RTOL), (q, d)


def test_batch_two_way_falls_back_to_simulate() -> None:
    scn = case("moving_force", 0.03, 1, "fixed", True, "two_way")
    designs = _designs(3)
    got = batch_peaks(scn, designs, quantities=["displacement"])
    for i, d in enumerate(designs):
        assert got["displacement"][i] == pytest.approx(_simulated(scn, d)["displacement"], rel=1e-9)


@pytest.mark.parametrize(
    ("designs", "kwargs", "match"),
    [
        (np.ones((4, 2)), {}, r"shape \(n, 3\)"),
        (np.array([[1.0, -1.0, 0.0]]), {}, "finite and > 0"),
        (np.array([[1.0, np.nan, 0.0]]), {}, "finite"),
        (np.ones((2, 3)), {"subsystem": 3}, "`subsystem`"),
        (np.ones((2, 3)), {"quantities": ["speed"]}, "unknown"),
    ],
)
def test_batch_rejects_bad_input(
    designs: np.ndarray, kwargs: dict[str, object], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        batch_peaks(example("parametric_5m"), designs, **kwargs)  # type: ignore[arg-type]


def test_batch_routes_ill_conditioned_designs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Designs above the condition limit go one by one through `simulate`, in place."""
    scn = case("linear_inertia", 0.03, 1, "fixed", True, "one_way")
    designs = _designs(4)
    fast = batch_peaks(scn, designs)
    monkeypatch.setattr(batch, "MAX_CONDITION", 0.0)  # every design counts as ill-conditioned
    slow = batch_peaks(scn, designs)
    for q in QUANTITIES:
        np.testing.assert_allclose(slow[q], fast[q], rtol=RTOL)


def test_windows_are_the_intervals_that_can_hold_the_peak() -> None:
    # upper bounds of 5 coarse intervals against the best sample
    upper = np.array([1.0, 0.4, 1.2, 0.1, 1.0])
    assert list(batch._reaching(upper, 1.0, 24)) == [0, 2, 4]
    assert list(batch._reaching(upper, 1.2, 24)) == [2]
    # more than `windows` reach: the highest bounds, in time order
    assert list(batch._reaching(upper, 0.3, 2)) in ([0, 2], [2, 4])  # 1.2 and a 1.0
    many = np.linspace(1.0, 2.0, 30)
    assert list(batch._reaching(many, 0.0, 24)) == list(range(6, 30))
    # a bound that is not a number may reach anything; a best that is not: the highest bounds
    assert list(batch._reaching(np.array([np.nan, 0.5, np.nan]), 1.0, 24)) == [0, 2]
    assert list(batch._reaching(upper, np.nan, 1)) == [2]
