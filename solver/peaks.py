"""Peaks ``max |x(t)|`` of piecewise exponential sums, refined by Newton steps.

On each segment the terms of a channel split at a cut frequency into a low part, sampled on a
coarse grid that brackets its extrema, and a high tail whose size is bounded term by term.
Only the intervals where the coarse samples plus the bounds could reach the best value found
are sampled again, densely enough for every significant term; the local maxima there that the
grid's error bound lets reach the best sample are refined with safeguarded Newton steps on the
closed-form derivative. Grids are built by `solver.expsum.compiled_exp_grid`; a segment's whole
search is one compiled kernel (numba). The result is the same as a dense scan at a fraction of
its cost.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Protocol

import numba
import numpy as np
from numpy.typing import NDArray

from solver.expsum import Complex, ExpSum, Int, Real, compiled_exp_grid, reach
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
    "i8(c16[::1], i8[::1], c16[:, ::1], c16[:, ::1], f8[::1], i8[::1], f8, b1[:, ::1], f8[::1],"
    " b1, f8, i8, i8, f8, f8[::1], f8[::1], i8[::1], f8[::1], f8[::1])"
)
#: `_segment_kernel`'s signature
_SEGMENT = "i8(c16[::1], i8[::1], c16[:, ::1], f8, b1, f8[::1], f8[::1], i8[::1], f8[::1], f8[::1])"
#: Coarse samples evaluated at once (memory bound)
_BLOCK = 4096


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
    values, times = np.zeros(chans), np.zeros(chans)
    rows = np.empty(MAX_CANDIDATES * chans, np.int64)
    val, tc = np.empty(rows.size), np.empty(rows.size)
    c = np.ascontiguousarray  # (the kernel takes C-ordered arrays)
    found = 0
    if e.s.size and length > 0:
        found = _segment_kernel(
            c(e.s), c(e.q), c(e.a), float(length), rivals, values, times, rows, val, tc
        )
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
def _slopes(
    s: Complex, q: Int, a: Complex, c: int, t: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """First and second derivatives of channel c at local time t (s): of ``t**q exp(s t)``,
    ``(s t**q + q t**(q-1)) exp(s t)`` and ``(s**2 t**q + 2 q s t**(q-1) + q (q-1) t**(q-2))
    exp(s t)``."""
    d = dd = 0.0
    for k in range(s.size):
        z = a[c, k] * np.exp(s[k] * t)
        p = q[k]
        if p == 0:
            d += (z * s[k]).real
            dd += (z * s[k] * s[k]).real
            continue
        t0, t1 = t**p, p * t ** (p - 1)
        t2 = p * (p - 1) * t ** (p - 2) if p > 1 else 0.0
        d += (z * (s[k] * t0 + t1)).real
        dd += (z * (s[k] * s[k] * t0 + 2.0 * s[k] * t1 + t2)).real
    return d, dd


@numba.njit(_DENSE_REFINE, cache=True)
def _dense_refine(
    s: Complex,
    q: Int,
    a: Complex,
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
    closed-form derivatives (`_slopes`) and written to `rows`, `val`, `tc`; a refined value
    above the best sample replaces it.
    """
    C, K = a.shape
    F, n_f = starts.size, grid.shape[0]
    powered = K > 0 and q.max() > 0
    for c in range(C):  # (a channel with no flagged interval, e.g. not finite: all of them)
        if not maybe[c].any():
            maybe[c] = True
    xs = np.full((C, F * n_f), -1.0)  # |x| where the channel is flagged, else -1
    shift = np.empty((F, K), np.complex128)  # exp(s_k start_f)
    for f in range(F):
        for k in range(K):
            shift[f, k] = np.exp(s[k] * starts[f])
    if powered:  # t**q exp(s t) does not shift by a factor: each interval's basis, then a @ it
        B = np.empty((K, n_f), np.complex128)
        for f in range(F):
            live = np.flatnonzero(maybe[:, f])  # the interval's flagged channels
            for k in range(K):
                for j in range(n_f):
                    B[k, j] = shift[f, k] * grid[j, k] * (starts[f] + j * h_f) ** q[k]
            X = a[live] @ B
            for i in range(live.size):
                for j in range(n_f):
                    xs[live[i], f * n_f + j] = abs(X[i, j].real)
    else:  # each flagged (interval, channel)'s coefficients at its start, against exp(s j h_f)
        FT = np.empty((2 * K, n_f))
        FT[0::2], FT[1::2] = grid.real.T, -grid.imag.T
        pf, pc = np.nonzero(maybe.T)  # by interval, then channel
        block = max(1, GRID_CELLS // max(1, 2 * K))  # pairs at once (memory bound)
        for p0 in range(0, pf.size, block):
            p1 = min(pf.size, p0 + block)
            ZT = np.empty((p1 - p0, 2 * K))
            for i in range(p0, p1):
                for k in range(K):
                    z = a[pc[i], k] * shift[pf[i], k]
                    ZT[i - p0, 2 * k], ZT[i - p0, 2 * k + 1] = z.real, z.imag
            X = ZT @ FT
            for i in range(p0, p1):
                for j in range(n_f):
                    xs[pc[i], pf[i] * n_f + j] = abs(X[i - p0, j])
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
            joined_prev = j > 0 or (f > 0 and flagged[f - 1] == flagged[f] - 1 and maybe[c, f - 1])
            joined_next = j < n_f - 1 or (
                f < F - 1 and flagged[f + 1] == flagged[f] + 1 and maybe[c, f + 1]
            )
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
                d, dd = _slopes(s, q, a, c, t)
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


_samples = numba.njit(cache=True)(samples)


@numba.njit(_SEGMENT, cache=True)
def _segment_kernel(
    s: Complex,
    q: Int,
    a: Complex,
    length: float,
    rivals: bool,
    values: Real,
    times: Real,
    rows: Int,
    val: Real,
    tc: Real,
) -> int:  # pragma: no cover - compiled; run by every simulation
    """`_segment` on ``Re sum_k a[c, k] t**q[k] exp(s[k] t)`` over ``[0, length]`` (s): the
    coarse pass, the tail's bound and the flagged intervals, then `_dense_refine`, which
    fills `values`, `times` and the contenders' `rows`, `val`, `tc`; returns their count."""
    C, K = a.shape
    powered = q.max() > 0
    rate = np.abs(s) + q / max(length, 1e-300)
    amp = np.empty((C, K))  # each term's largest size on the segment
    grow = reach(s, q, length)
    for k in range(K):
        for c in range(C):
            amp[c, k] = abs(a[c, k]) * grow[k]
    cut, fine = _rates(rate, np.abs(s.imag), amp, amp.sum(axis=1))
    if fine < 0.0:  # no significant term
        return 0
    # coarse pass: the low terms, below the cut
    low = np.flatnonzero(rate <= cut)
    high = np.flatnonzero(rate > cut)
    n_c = _samples(length, max(cut, 1e-12), COARSE_SAMPLES_PER_PERIOD, MAX_GRID)
    h_c = length / (n_c - 1)
    x_lo = np.empty((C, n_c))  # |x_lo|, by blocks of samples as one real product each
    lo = np.empty((C, 2 * low.size))
    for i in range(low.size):
        lo[:, 2 * i], lo[:, 2 * i + 1] = a[:, low[i]].real, -a[:, low[i]].imag
    s_lo = s[low].copy()
    for j0 in range(0, n_c, _BLOCK):
        m = min(_BLOCK, n_c - j0)
        g = compiled_exp_grid(s_lo, h_c, m)
        basis = np.empty((2 * low.size, m))
        for i in range(low.size):
            shift = np.exp(s_lo[i] * (j0 * h_c))
            for j in range(m):
                z = g[j, i] * shift
                if powered:
                    z *= ((j0 + j) * h_c) ** q[low[i]]
                basis[2 * i, j], basis[2 * i + 1, j] = z.real, z.imag
        x_lo[:, j0 : j0 + m] = np.abs(lo @ basis)
    # |x - x_lo| is at most the tail's amplitudes, decaying: `bound` at every coarse sample,
    # so the best sample less its bound is a value some time of the segment reaches; the
    # decay at the start of each block of samples bounds it over the block
    bound = np.zeros((C, (n_c + DECAY_BLOCK - 1) // DECAY_BLOCK))
    for b in range(bound.shape[1]):
        t = b * DECAY_BLOCK * h_c
        for kh in high:
            decay = np.exp(min(s[kh].real, 0.0) * t)
            for c in range(C):
                bound[c, b] += amp[c, kh] * decay
    best = np.full(C, -np.inf)
    for c in range(C):
        for j in range(n_c):
            best[c] = max(best[c], x_lo[c, j] - bound[c, j // DECAY_BLOCK])
    # |x| <= |x_lo| + bound on each interval: x_lo deviates from its chord by at most
    # h^2/8 max|x_lo''|, and the tail is bounded from the interval's left end
    curv = np.zeros(C)
    for kl in low:
        for c in range(C):
            curv[c] += amp[c, kl] * rate[kl] ** 2
    curv *= h_c**2 / 8.0
    maybe = np.zeros((C, n_c - 1), np.bool_)
    for c in range(C):
        for j in range(n_c - 1):
            chord = max(x_lo[c, j], x_lo[c, j + 1])
            maybe[c, j] = chord + curv[c] + bound[c, j // DECAY_BLOCK] >= best[c]
    # dense pass on the intervals where any channel may peak, all at once
    flagged = np.flatnonzero(maybe.sum(axis=0) > 0)
    F = flagged.size
    if not F:  # only if the samples are not finite: no interval can hold the peak
        return 0
    most = min(MAX_GRID, MAX_GRID // F + 1)  # the flagged intervals share a bound
    n_f = max(2, _samples(h_c, fine, SAMPLES_PER_PERIOD, most))
    r = 1
    if n_f * K > GRID_CELLS:  # the grid of exp(s t) would be too large: split
        # each flagged interval into r pieces, balancing the grid against each piece's start
        # coefficients (memory ~ K (n_f / r + F r C))
        side = max(64, int(math.sqrt(F * n_f * C)))
        r = -(-(n_f - 1) // (side - 1))
        n_f = -(-(n_f - 1) // r) + 1
    starts = np.empty(F * r)
    pieces = np.empty(F * r, np.int64)
    mask = np.empty((C, F * r), np.bool_)
    for f in range(F):
        for i in range(r):
            starts[f * r + i] = h_c * flagged[f] + (h_c / r) * i
            pieces[f * r + i] = r * flagged[f] + i
            mask[:, f * r + i] = maybe[:, flagged[f]]
    h_f = h_c / r / (n_f - 1)
    # between samples a maximum exceeds its best sample by at most h^2/8 max|x''|
    slack = (amp * rate**2).sum(axis=1) * h_f**2 / 8.0
    return _dense_refine(
        s, q, a, compiled_exp_grid(s, h_f, n_f), starts, pieces, h_f, mask, slack, rivals,
        CANDIDATE_RATIO, MAX_CANDIDATES, NEWTON_STEPS, length, values, times, rows, val, tc,
    )  # fmt: skip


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
    rows, when = [], []
    visit: Sequence[int] = range(len(pieces))
    bounds = np.full((len(pieces), channels), np.inf)
    if not rivals:  # the segments likeliest to hold a peak first: `_bound` skips the rest
        c = np.ascontiguousarray
        for i, p in enumerate(pieces):
            bounds[i] = _bound(c(p.outputs.s), c(p.outputs.q), c(p.outputs.a), p.length)
        top = bounds.max(axis=0)
        score = (bounds / np.where(top > 0, top, 1.0)).max(axis=1)
        visit = np.argsort(-score, kind="stable").tolist()
    for i in visit:
        p = pieces[i]
        if (bounds[i] < values).all():  # no channel can peak here
            continue
        v, t, (r, _, tc) = _segment(p.outputs, p.length, rivals)
        t = p.start + t
        better = (v > values) | ((v == values) & (t < times))  # (ties: the earliest)
        values[better], times[better] = v[better], t[better]
        if rivals:
            rows.append(r)
            when.append(p.start + tc)
    if not rivals:
        return values, times, []
    r, tc = np.concatenate(rows), np.concatenate(when)
    order = np.argsort(r, kind="stable")  # per channel, in time order
    edges = np.searchsorted(r[order], np.arange(channels + 1))
    return values, times, [tc[order[a:b]] for a, b in itertools.pairwise(edges)]


@numba.njit("f8[::1](c16[::1], i8[::1], c16[:, ::1], f8)", cache=True)
def _bound(s: Complex, q: Int, a: Complex, length: float) -> Real:  # pragma: no cover
    """Per channel, a bound of ``|x|`` on ``[0, length]`` (s): ``sum_k |a_k| reach_k``."""
    C, K = a.shape
    out = np.zeros(C)
    grow = reach(s, q, length)
    for k in range(K):
        for c in range(C):
            out[c] += abs(a[c, k]) * grow[k]
    return out


def sample(pieces: Sequence[Piece], t: Real) -> Real:
    """Values of every channel at global times `t` (s), shape (channels, len(t))."""
    out = np.zeros((pieces[0].outputs.channels, t.size))
    for k, p in enumerate(pieces):
        last = k == len(pieces) - 1
        m = (t >= p.start) & ((t < p.start + p.length) | last)
        if m.any():
            out[:, m] = p.outputs(t[m] - p.start)
    return out
