"""Batched design evaluation against one full-accuracy simulation per design."""

from __future__ import annotations

import numpy as np
import pytest

from solver import QUANTITIES, Absorber, Scenario, _batch_poles, _batch_search, batch, simulate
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


def _crane(**beam: object) -> Scenario:
    """The crane cab of examples/table3_crane.json mounted at 30 m (mid second span of two),
    on a beam changed by `beam`, over the whole passage and 8 s after it."""
    scn = example("table3_crane")
    sub = scn.subsystems[0].model_copy(update={"position": 30.0})
    return scn.model_copy(
        update={"beam": scn.beam.model_copy(update=beam), "subsystems": [sub], "duration": 21.333}
    )


@pytest.mark.parametrize(
    "beam",
    [
        pytest.param({"spans": (20.0, 20.0)}, id="two-spans"),
        pytest.param({"supports": ("clamped", "clamped")}, id="clamped"),
        pytest.param(
            {"spans": (10.0, 20.0, 10.0), "supports": ("free", "pinned")}, id="three-spans-free"
        ),
    ],
)
def test_batch_matches_simulate_beyond_one_pinned_span(beam: dict[str, object]) -> None:
    """Mode shapes with hyperbolic parts give the base motion terms ``exp(beta v t)`` that
    grow across a segment: small where it starts, they are large where it ends (judged by
    their size at the start, they were dropped: the cab's relative displacement on two spans
    was 0.4 % low). Every quantity within 1e-7 of `simulate` (the batch's documented 1e-9,
    with room)."""
    scn = _crane(**beam)
    designs = np.array([[30.0, 6245.2, 0.002], [15.0, 3000.0, 40.0], [5.0, 800.0, 300.0]])
    got = batch_peaks(scn, designs)
    for i, d in enumerate(designs):
        want = _simulated(scn, d)
        for q in QUANTITIES:
            assert got[q][i] == pytest.approx(want[q], rel=1e-7), (q, d)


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


def _blocks(a: np.ndarray) -> np.ndarray:
    """The largest sample of each `_batch_search.BLOCK`, as `add_poles_abs` leaves them."""
    pad = np.full((-len(a) % _batch_search.BLOCK, a.shape[1]), -np.inf)
    return np.vstack([a, pad]).reshape(-1, _batch_search.BLOCK, a.shape[1]).max(axis=1)


def _reaching(samples: list[float], best: float, margin: float) -> list[int]:
    a = np.array(samples)[:, None]
    starts, offsets = _batch_search.reaching(a, _blocks(a), np.array([best]), np.array([margin]))
    return list(starts[offsets[0] : offsets[1]])


def test_windows_are_the_intervals_that_can_hold_the_peak() -> None:
    # 6 coarse samples: interval i reaches when max(a[i], a[i + 1]) + margin >= best
    a = [1.0, 0.3, 0.2, 1.1, 0.1, 0.0]
    assert _reaching(a, 1.1, 0.0) == [2, 3]
    assert _reaching(a, 1.1, 0.1) == [0, 2, 3]
    assert _reaching(a, 1.1, 0.85) == [0, 1, 2, 3]
    assert _reaching(a, 0.0, 0.0) == [0, 1, 2, 3, 4]
    assert _reaching([1.0] * 40, 1.0, 0.0) == list(range(39))  # however many reach
    # a sample or a margin that is not a number may reach anything
    assert _reaching([np.nan, 0.5, 0.0, 0.0, np.nan], 1.0, 0.0) == [0, 3]
    assert _reaching(a, 1.1, np.nan) == [0, 1, 2, 3, 4]
    # designs apart: each its own intervals
    two = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    starts, offsets = _batch_search.reaching(two, _blocks(two), np.ones(2), np.zeros(2))
    assert list(starts) == [0, 1]
    assert list(offsets) == [0, 1, 2]
    # across blocks: only the second block of 40 samples reaches
    long = np.zeros((40, 1))
    long[20] = 1.0
    assert _reaching(list(long[:, 0]), 1.0, 0.0) == [19, 20]


def test_cut_is_the_rate_above_which_the_amplitudes_fit_the_limit() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        n, k, p = rng.integers(1, 12), rng.integers(0, 8), rng.integers(1, 5)
        amp_p, rate_p = rng.random((n, k)), rng.random(k) * 10
        amp_h, rate_h = rng.random((n, p)), rng.random((n, p)) * 10
        limit = rng.random(n) * 2
        want = 0.0
        for d in range(n):  # every term, the fastest first, until the sum exceeds the limit
            rates, amps = np.r_[rate_p, rate_h[d]], np.r_[amp_p[d], amp_h[d]]
            over = np.cumsum(amps[np.argsort(-rates)]) > limit[d]
            if over.any():
                want = max(want, np.sort(rates)[::-1][np.argmax(over)])
        assert _batch_search.cut_rate(amp_p, rate_p, amp_h, rate_h, limit) == want


def test_modes_are_the_state_matrices_eigenpairs() -> None:
    """Bairstow's poles and the analytic modes against the state matrices, from ordinary to
    extreme absorbers (1e-4 to 1e6 N s/m, none; 0.01 to 1e4 kg; 1 to 1e8 N/m)."""
    rng = np.random.default_rng(2)
    d = np.exp(rng.uniform(np.log([0.01, 1.0, 1e-4]), np.log([1e4, 1e8, 1e6]), size=(4000, 3)))
    d[:40, 2] = 0.0
    for m1, k1, c1 in [(300.0, 54675.0, 40.5), (300.0, 54675.0, 0.0)]:
        lam, V, Vinv, cond = _batch_poles.modes(m1, k1, c1, d)
        A = _batch_poles.matrices(m1, k1, c1, d)
        residual = np.abs(A @ V - V * lam[:, None, :]).max(axis=(1, 2))
        assert (residual / np.abs(A).max(axis=(1, 2))).max() < 1e-12
        assert np.abs(Vinv @ V - np.eye(4)).max() < 1e-10
        assert (cond < batch.MAX_CONDITION).all()
        # the same poles as LAPACK's, in exact conjugate pairs (the folding relies on it)
        want = np.linalg.eigvals(A)
        gap = np.abs(lam[:, :, None] - want[:, None, :]).min(axis=2).max(axis=1)
        assert (gap / np.abs(want).max(axis=1)).max() < 1e-12
        im = np.sort(lam.imag, axis=1)
        assert (im + im[:, ::-1] == 0.0).all()
