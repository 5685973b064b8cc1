"""Peaks ``max |x(t)|`` of piecewise exponential sums, refined by Newton steps.

On each segment the terms of a channel split at a cut frequency into a low part, sampled on a
coarse grid that brackets its extrema, and a high tail whose size is bounded term by term.
Only the intervals where the coarse samples plus the bounds could reach the best value found
are sampled again, densely enough for every significant term; the local maxima there that the
grid's error bound lets reach the best sample are refined with safeguarded Newton steps on the
closed-form derivative. Grids are built by `solver.expsum.exp_grid`; the dense pass and the
refinement are one compiled kernel (numba). The result is the same as a dense scan at a
fraction of its cost.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numba
import numpy as np
from numpy.typing import NDArray

from solver.expsum import Complex, ExpSum, Int, Real, exp_grid
from solver.tolerances import (
    CANDIDATE_RATIO,
    COARSE_SAMPLES_PER_PERIOD,
    GRID_CELLS,
    MAX_CANDIDATES,
    MAX_GRID,
    NEWTON_STEPS,
    SAMPLES_PER_PERIOD,
    SIGNIFICANT,
    TAIL,
    samples,
)

#: Coarse samples over which the tail's bound takes its value at the first (it decays).
DECAY_BLOCK = 16

#: `_dense_refine`'s signature
_DENSE_REFINE = (
    "i8(c16[::1], i8[::1], c16[:, ::1], c16[::1], i8[::1], c16[:, ::1], c16[::1], i8[::1],"
    " c16[:, ::1], c16[:, ::1], f8[::1], i8[::1], f8, b1[:, ::1], f8[::1], b1, f8, i8, i8, f8,"
    " f8[::1], f8[::1], i8[::1], f8[::1], f8[::1])"
)


class Piece(Protocol):
    """A segment of piecewise histories (see `solver.closed_form.Segment`)."""

    @property
    def start(self) -> float: ...

    @property
    def length(self) -> float: ...

    @property
    def outputs(self) -> ExpSum: ...


def segment_peaks(e: ExpSum, length: float) -> tuple[Real, Real]:
    """Per channel, ``max |x|`` on ``[0, length]`` (s) and its local time (s)."""
    values, times, _ = _segment(e, length)
    return values, times


def _segment(
    e: ExpSum, length: float, rivals: bool = False
) -> tuple[Real, Real, tuple[np.ndarray, Real, Real]]:
    """Peaks per channel, and the refined contenders: (channel, value, local time) arrays.

    The contenders are the local maxima whose dense sample is within the grid's error bound of
    the best sample (only they can hold the peak); with `rivals`, also every local maximum
    within `CANDIDATE_RATIO` of the best.
    """
    chans = e.channels
    none = (np.zeros(0, int), np.zeros(0), np.zeros(0))
    values, times = np.zeros(chans), np.zeros(chans)
    if e.s.size == 0 or length <= 0:
        return values, times, none
    rate = np.abs(e.s) + e.q / max(length, 1e-300)
    amp = np.abs(e.a) * np.power(max(length, 1.0), e.q)[None, :]
    cut, fine = _rates(rate, np.abs(e.s.imag), amp, amp.sum(axis=1))
    if fine < 0.0:  # no significant term
        return values, times, none
    # coarse pass: the low terms, below the cut
    low = rate <= cut
    n_c = samples(length, max(cut, 1e-12), COARSE_SAMPLES_PER_PERIOD, MAX_GRID)
    h_c = length / (n_c - 1)
    t_c = h_c * np.arange(n_c)
    x_lo = ExpSum(e.s[low], e.q[low], e.a[:, low]).uniform(h_c, n_c)
    # |x - x_lo| is at most the tail's amplitudes, decaying: `bound` at every coarse sample,
    # so the best sample less its bound is a value some time of the segment reaches
    if low.all():
        bound = np.zeros((chans, n_c))
    else:  # the decay at the start of each block of samples bounds it over the block
        decay = np.exp(np.multiply.outer(np.minimum(e.s[~low].real, 0.0), t_c[::DECAY_BLOCK]))
        bound = np.repeat(amp[:, ~low] @ decay, DECAY_BLOCK, axis=1)[:, :n_c]
    best = (np.abs(x_lo) - bound).max(axis=1)
    # |x| <= |x_lo| + bound on each interval: x_lo deviates from its chord by at most
    # h^2/8 max|x_lo''|, and the tail is bounded from the interval's left end
    curv = (amp[:, low] * rate[low] ** 2).sum(axis=1) * h_c**2 / 8.0
    chord = np.maximum(np.abs(x_lo[:, :-1]), np.abs(x_lo[:, 1:]))
    maybe = chord + curv[:, None] + bound[:, :-1] >= best[:, None]

    # dense pass on the intervals where any channel may peak, all at once
    flagged = np.flatnonzero(maybe.any(axis=0))
    if not flagged.size:  # only if the samples are not finite: no interval can hold the peak
        return values, times, none
    most = min(MAX_GRID, MAX_GRID // flagged.size + 1)  # the flagged intervals share a bound
    n_f = max(2, samples(h_c, fine, SAMPLES_PER_PERIOD, most))
    starts, mask = h_c * flagged.astype(float), maybe[:, flagged]
    if n_f * e.s.size > GRID_CELLS:  # the grid of exp(s t) would be too large: split
        # each flagged interval into r pieces, balancing the grid against each piece's start
        # coefficients (memory ~ K (n_f / r + F r C))
        side = max(64, math.isqrt(flagged.size * n_f * chans))
        r = -(-(n_f - 1) // (side - 1))
        n_f = -(-(n_f - 1) // r) + 1
        starts = (starts[:, None] + (h_c / r) * np.arange(r)).ravel()
        flagged = (r * flagged[:, None] + np.arange(r)).ravel()
        mask = np.repeat(mask, r, axis=1)
        h_c = h_c / r
    h_f = h_c / (n_f - 1)
    # between samples a maximum exceeds its best sample by at most h^2/8 max|x''|
    slack = (amp * rate**2).sum(axis=1) * h_f**2 / 8.0
    d1 = e.derivative() if e.q.any() else e  # (without powers the kernel scales by s)
    d2 = d1.derivative() if e.q.any() else e
    rows = np.empty(MAX_CANDIDATES * chans, np.int64)
    val, tc = np.empty(rows.size), np.empty(rows.size)
    c = np.ascontiguousarray  # (the kernel takes C-ordered arrays)
    found = _dense_refine(
        c(e.s), c(e.q), c(e.a), c(d1.s), c(d1.q), c(d1.a), c(d2.s), c(d2.q), c(d2.a),
        exp_grid(e.s, h_f, n_f), starts, flagged, h_f,
        c(mask), slack, rivals, CANDIDATE_RATIO,
        MAX_CANDIDATES, NEWTON_STEPS, length, values, times, rows, val, tc,
    )  # fmt: skip
    return values, times, (rows[:found], val[:found], tc[:found])


@numba.njit("f8(f8[::1], f8[:, ::1], f8[::1], f8)", cache=True)
def _cut(rate: Real, amp: Real, total: Real, tail: float) -> float:  # pragma: no cover
    """The cut rule (`solver.tolerances.TAIL`): the lowest rate whose tail, the terms above
    it, holds at most `tail` of every channel's `total` (0 when every term may go)."""
    C, K = amp.shape
    order = np.argsort(rate)
    acc = np.zeros(C)
    for i in range(K - 1, -1, -1):  # from the fastest term down, until a tail is too large
        for c in range(C):
            acc[c] += amp[c, order[i]]
        for c in range(C):
            if not acc[c] <= tail * total[c]:
                return rate[order[i]]
    return 0.0


@numba.njit("UniTuple(f8, 2)(f8[::1], f8[::1], f8[:, ::1], f8[::1])", cache=True)
def _rates(
    rate: Real, imag: Real, amp: Real, total: Real
) -> tuple[float, float]:  # pragma: no cover - compiled; run by every simulation
    """The coarse cut (`cut_rate` with `TAIL`) and the fine rate, the highest `imag` (rad/s)
    of a term significant in some channel (-1 when none is). `amp` (C, K) holds the terms'
    amplitudes, `rate` (K,) their rates, `total` (C,) each channel's sum."""
    C, K = amp.shape
    fine = -1.0
    for k in range(K):
        for c in range(C):
            if amp[c, k] > 0.0 and amp[c, k] >= SIGNIFICANT * total[c]:
                fine = max(fine, imag[k])
                break
    return _cut(rate, amp, total, TAIL), fine


def cut_rate(rate: Real, amp: Real, tail: float) -> float:
    """The lowest of the terms' `rate` (K,) whose tail, the terms above it, holds at most
    `tail` of each channel's amplitude `amp` (C, K): the rule every grid's cut follows (the
    batch's `cut_rate` applies it per design)."""
    a = np.ascontiguousarray(amp, float)
    return float(_cut(np.ascontiguousarray(rate, float), a, a.sum(axis=1), float(tail)))


@numba.njit(cache=True)
def _value(s: Complex, q: Int, a: Complex, c: int, t: float) -> float:  # pragma: no cover
    """Channel c of the sum at local time t (s): ``Re sum_k a[c, k] t**q_k exp(s_k t)``."""
    v = 0.0
    for k in range(s.size):
        v += (a[c, k] * np.exp(s[k] * t)).real * t ** q[k]
    return v


@numba.njit(cache=True)
def _slopes(s: Complex, a: Complex, c: int, t: float) -> tuple[float, float]:  # pragma: no cover
    """First and second derivatives of channel c of a sum without powers at local time t."""
    d = dd = 0.0
    for k in range(s.size):
        z = a[c, k] * s[k] * np.exp(s[k] * t)
        d += z.real
        dd += (z * s[k]).real
    return d, dd


@numba.njit(_DENSE_REFINE, cache=True)
def _dense_refine(
    s: Complex,
    q: Int,
    a: Complex,
    s1: Complex,
    q1: Int,
    a1: Complex,
    s2: Complex,
    q2: Int,
    a2: Complex,
    grid: Complex,
    starts: Real,
    flagged: Int,
    h_f: float,
    maybe: NDArray[np.bool_],
    slack: Real,
    rivals: bool,
    ratio: float,
    most: int,
    newton: int,
    length: float,
    values: Real,
    times: Real,
    rows: Int,
    val: Real,
    tc: Real,
) -> int:  # pragma: no cover - compiled; run by every simulation
    """Dense pass and refinement of one segment's channels; returns the contenders' count.

    The flagged coarse intervals (index `flagged`, local start `starts`, s) are sampled on
    step `h_f` (`grid` holds ``exp(s j h_f)``); `values`, `times` receive each channel's best
    sample. The local maxima of channel c within `slack[c]` of its best (or, with `rivals`,
    `ratio` of it), at most `most` per channel, are refined by safeguarded Newton steps on the
    derivatives (``(s1, q1, a1)`` and ``(s2, q2, a2)``; with no powers, ``a s`` and ``a s**2``)
    and written to `rows`, `val`, `tc`; a refined value above the best sample replaces it.
    """
    C, K = a.shape
    F, n_f = starts.size, grid.shape[0]
    powered = K > 0 and q.max() > 0
    xs = np.empty((C, F * n_f))
    if powered:  # t**q exp(s t) does not shift by a factor: each interval's basis, then a @ it
        B = np.empty((K, n_f), np.complex128)
        for f in range(F):
            for k in range(K):
                shift = np.exp(s[k] * starts[f])
                for j in range(n_f):
                    B[k, j] = shift * grid[j, k] * (starts[f] + j * h_f) ** q[k]
            X = a @ B
            for c in range(C):
                for j in range(n_f):
                    xs[c, f * n_f + j] = abs(X[c, j].real)
    else:  # each interval's coefficients at its start, against exp(s j h_f)
        FT = np.empty((2 * K, n_f))
        FT[0::2], FT[1::2] = grid.real.T, -grid.imag.T
        block = max(1, GRID_CELLS // max(1, C * 2 * K))  # intervals at once (memory bound)
        for f0 in range(0, F, block):
            f1 = min(F, f0 + block)
            ZT = np.empty(((f1 - f0) * C, 2 * K))
            for f in range(f0, f1):
                for k in range(K):
                    shift = np.exp(s[k] * starts[f])
                    for c in range(C):
                        z = a[c, k] * shift
                        r = (f - f0) * C + c
                        ZT[r, 2 * k], ZT[r, 2 * k + 1] = z.real, z.imag
            X = ZT @ FT
            for f in range(f0, f1):
                for c in range(C):
                    for j in range(n_f):
                        xs[c, f * n_f + j] = abs(X[(f - f0) * C + c, j])
    for c in range(C):
        top = np.argmax(xs[c])
        values[c], times[c] = xs[c, top], starts[top // n_f] + (top % n_f) * h_f
    found = 0
    cand = np.empty(F * n_f, np.int64)
    scale = 1e-14 * max(length, 1.0)
    for c in range(C):
        # local maxima in time order; a run of flagged intervals ends before a gap
        got = 0
        for m in range(F * n_f):
            f, j = m // n_f, m % n_f
            if not maybe[c, f]:
                continue
            x = xs[c, m]
            joined_prev = j > 0 or (f > 0 and flagged[f - 1] == flagged[f] - 1)
            joined_next = j < n_f - 1 or (f < F - 1 and flagged[f + 1] == flagged[f] + 1)
            if joined_prev and not x >= xs[c, m - 1]:
                continue
            if joined_next and not x > xs[c, m + 1]:
                continue
            if x >= values[c] - slack[c] or (rivals and x >= ratio * values[c]):
                cand[got] = m
                got += 1
        if got > most:  # keep the channel's best few, in time order
            keep = np.sort(cand[:got][np.argsort(-xs[c][cand[:got]])[:most]])
            cand[:most] = keep
            got = most
        best_v, best_t = values[c], times[c]
        for g in range(got):
            t = starts[cand[g] // n_f] + (cand[g] % n_f) * h_f
            lo, hi = max(t - h_f, 0.0), min(t + h_f, length)
            for _ in range(newton):
                if powered:
                    d, dd = _value(s1, q1, a1, c, t), _value(s2, q2, a2, c, t)
                else:
                    d, dd = _slopes(s, a, c, t)
                new = min(max(t - (d / dd if dd != 0 else 0.0), lo), hi)
                done = abs(new - t) <= scale
                t = new
                if done:
                    break
            v = abs(_value(s, q, a, c, t))
            rows[found], val[found], tc[found] = c, v, t
            found += 1
            if v > best_v:
                best_v, best_t = v, t
        values[c], times[c] = best_v, best_t
    return found


def peaks(pieces: Sequence[Piece]) -> tuple[Real, Real]:
    """Per channel, the peak ``max |x(t)|`` over all pieces and its time (s)."""
    values, times, _ = _peaks(pieces, rivals=False)
    return values, times


def peaks_and_contenders(pieces: Sequence[Piece]) -> tuple[Real, Real, list[Real]]:
    """Peaks and times per channel, and per channel the times (s) of every local maximum that
    came within `CANDIDATE_RATIO` of its segment's best: the peak's rivals."""
    return _peaks(pieces, rivals=True)


def _peaks(pieces: Sequence[Piece], rivals: bool) -> tuple[Real, Real, list[Real]]:
    channels = pieces[0].outputs.channels
    values, times = np.zeros(channels), np.zeros(channels)
    found: list[list[Real]] = [[] for _ in range(channels)]
    for p in pieces:
        v, t, (rows, _, tc) = _segment(p.outputs, p.length, rivals)
        better = v > values
        values[better], times[better] = v[better], p.start + t[better]
        for c in range(channels):
            found[c].append(p.start + tc[rows == c])
    return values, times, [np.concatenate(r) for r in found]


def sample(pieces: Sequence[Piece], t: Real) -> Real:
    """Values of every channel at global times `t` (s), shape (channels, len(t))."""
    out = np.zeros((pieces[0].outputs.channels, t.size))
    for k, p in enumerate(pieces):
        last = k == len(pieces) - 1
        m = (t >= p.start) & ((t < p.start + p.length) | last)
        if m.any():
            out[:, m] = p.outputs(t[m] - p.start)
    return out
