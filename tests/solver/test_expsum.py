"""Exponential grids by doubling against direct exponentials."""

from __future__ import annotations

import numpy as np
import pytest

from solver.expsum import ExpSum, exp_grid, re_matmul


def _exponents() -> np.ndarray:
    rng = np.random.default_rng(3)
    # forced terms (pure imaginary), lightly and heavily damped modes, a real decay
    return np.concatenate(
        [
            1j * rng.uniform(0.01, 2000.0, 8),
            -rng.uniform(0.01, 40.0, 8) + 1j * rng.uniform(1.0, 2000.0, 8),
            [-3.0 + 0j],
        ]
    )


@pytest.mark.parametrize("n", [1, 2, 3, 64, 1000, 4097])
def test_exp_grid_matches_exp(n: int) -> None:
    s, step = _exponents(), 20.0 / 999
    direct = np.exp(np.multiply.outer(step * np.arange(n), s))
    grid = exp_grid(s, step, n)
    assert grid.shape == (n, s.size)
    # a phase w t carries a rounding of about eps w t in either way of computing it
    assert np.abs(grid - direct).max() <= 1e-15 * (1.0 + np.abs(s).max() * step * n)


def test_exp_grid_flushes_instead_of_subnormals() -> None:
    s = np.array([-50.0 + 3j, -1.0 + 0j])
    grid = exp_grid(s, 0.1, 2000)  # exp(-50 t) underflows past t = 14 s
    tiny = np.abs(grid)
    assert not ((tiny > 0) & (tiny < np.finfo(float).tiny)).any()
    t = 0.1 * np.arange(2000)
    assert np.abs(grid[:, 0] - np.exp(s[0] * t)).max() <= 1e-15
    np.testing.assert_allclose(grid[:, 1].real, np.exp(-t), rtol=1e-12)


def test_uniform_and_re_matmul_match_direct_evaluation() -> None:
    s = _exponents()
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, s.size)) + 1j * rng.normal(size=(3, s.size))
    e = ExpSum(s, np.zeros(s.size, np.int64), a)
    t = 0.37 + 0.01 * np.arange(500)
    np.testing.assert_allclose(e.uniform(0.01, 500, start=0.37), e(t), rtol=0, atol=1e-11)
    g = rng.normal(size=(7, s.size)) + 1j * rng.normal(size=(7, s.size))
    np.testing.assert_allclose(re_matmul(g, a), (g @ a.T).real, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_cut_rate_is_the_rule_it_states(seed: int) -> None:
    """`cut_rate`: the lowest rate whose strictly higher terms hold at most `tail` of the
    amplitude, against a plain sort-and-sum statement of the rule."""
    from solver.peaks import cut_rate

    rng = np.random.default_rng(seed)
    rate = rng.uniform(0.0, 100.0, 40)
    amp = rng.exponential(1.0, (1, 40))
    for tail in (0.0, 1e-2, 3e-2, 0.5, 1.0):
        order = np.argsort(rate)
        above = np.cumsum(amp[0, order][::-1])[::-1]  # the tail from each term up
        ok = above <= tail * amp.sum()
        first = int(np.argmax(ok)) if ok.any() else rate.size
        want = float(rate[order[first - 1]]) if first > 0 else 0.0
        assert cut_rate(rate, amp, tail) == want


def test_a_split_dense_grid_finds_the_same_peaks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past `GRID_CELLS` the dense pass splits its intervals (hundreds of modes once asked
    for 10 GB): the peaks are those of the unsplit pass and of a dense scan."""
    from solver import peaks

    rng = np.random.default_rng(5)
    k = 300  # a slow mode and a faint fast tail: a coarse grid, a fine step
    omega = np.concatenate([[2.0], np.sort(rng.uniform(1e2, 3e4, k - 1))])
    s = (-0.2 + 1j * omega).astype(complex)
    a = (rng.normal(size=(2, k)) + 1j * rng.normal(size=(2, k))) * 1e-4 / np.arange(1, k + 1)
    a[:, 0] = 1j  # -sin(2 t): the peak lies inside the segment
    e = ExpSum(s, np.zeros(k, np.int64), a)
    whole = peaks.segment_peaks(e, 2.0)
    monkeypatch.setattr(peaks, "GRID_CELLS", 2_000)
    split = peaks.segment_peaks(e, 2.0)
    np.testing.assert_allclose(split[0], whole[0], rtol=1e-13)
    np.testing.assert_allclose(split[1], whole[1], atol=1e-9)
    assert np.all(split[1] > 0.5)
    t = np.linspace(0.0, 2.0, 100_001)  # (its step misses up to 5e-6 of the fast tail's top)
    scan = np.abs(e(t)).max(axis=1)
    assert np.all(split[0] >= scan * (1 - 1e-12))
    assert np.all(split[0] <= scan * (1 + 1e-5))
