"""Peaks ``max |x(t)|`` of piecewise exponential sums, refined by Newton steps.

On each segment the terms of a channel split at a cut frequency into a low part, sampled on a
coarse grid that brackets its extrema, and a high tail whose size is bounded term by term.
Only the intervals where the coarse samples plus the bounds could reach the best value found
are sampled again, densely enough for every significant term; the local maxima there that the
grid's error bound lets reach the best sample are refined with safeguarded Newton steps on the
closed-form derivative. Grids are built by `solver.expsum.exp_grid`. The result is the same as
a dense scan at a fraction of its cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from solver.expsum import ExpSum, Real, exp_grid, re_matmul

#: Samples per period of the highest significant frequency on the dense grid.
SAMPLES_PER_PERIOD = 12
#: Samples per period of the cut frequency on the coarse grid.
COARSE_SAMPLES_PER_PERIOD = 16
#: Terms below this fraction of a channel's total amplitude do not set the dense step.
SIGNIFICANT = 1e-9
#: The tail above the cut frequency holds at most this fraction of a channel's amplitude.
TAIL = 3e-2
#: Largest number of samples on one segment, coarse or dense (time bound).
MAX_GRID = 400_000
#: Newton iterations at most; they stop earlier at convergence.
NEWTON_STEPS = 30
#: Local maxima of dense samples within this fraction of the best are a peak's rivals
#: (refined and returned by `peaks_and_contenders`).
CANDIDATE_RATIO = 0.9
#: Candidates refined per channel and segment at most.
MAX_CANDIDATES = 12


class Piece(Protocol):
    """A segment of piecewise histories (see `solver.closed_form.Segment`)."""

    @property
    def start(self) -> float: ...

    @property
    def length(self) -> float: ...

    @property
    def outputs(self) -> ExpSum: ...


def _count(length: float, omega: float, per_period: int) -> int:
    return int(min(MAX_GRID, max(16, np.ceil(length * omega * per_period / (2 * np.pi)) + 1)))


def _at(e: ExpSum, rows: np.ndarray, t: Real) -> Real:
    """Channel ``rows[i]`` of `e` at local time ``t[i]``."""
    return np.einsum("ik,ki->i", e.a[rows], e.basis(t)).real


def _refine(
    e: ExpSum, rows: np.ndarray, tc: Real, lo: Real, hi: Real, length: float
) -> tuple[Real, Real]:
    """Safeguarded Newton steps on ``x' = 0`` from ``tc`` within ``[lo, hi]``; |x| and times."""
    if e.q.any():
        d1 = e.derivative()
        d2 = d1.derivative()

        def slopes(t: Real) -> tuple[Real, Real]:
            return _at(d1, rows, t), _at(d2, rows, t)

    else:  # one basis serves both derivatives
        a1 = e.a[rows] * e.s
        a2 = a1 * e.s

        def slopes(t: Real) -> tuple[Real, Real]:
            b = np.exp(np.multiply.outer(t, e.s))
            return np.einsum("ik,ik->i", a1, b).real, np.einsum("ik,ik->i", a2, b).real

    for _ in range(NEWTON_STEPS):
        g, h = slopes(tc)
        step = np.where(h != 0, g / np.where(h != 0, h, 1.0), 0.0)
        new = np.clip(tc - step, lo, hi)
        done = np.abs(new - tc) <= 1e-14 * max(length, 1.0)
        tc = new
        if done.all():
            break
    return np.abs(_at(e, rows, tc)), tc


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
    total = amp.sum(axis=1, keepdims=True)
    significant = (amp >= SIGNIFICANT * total) & (amp > 0)
    if not significant.any():
        return values, times, none
    fine = float(np.abs(e.s.imag[significant.any(axis=0)]).max())

    # coarse pass: the cut is the lowest rate whose tail holds at most TAIL of every channel
    order = np.argsort(rate)
    tail = np.cumsum(amp[:, order[::-1]], axis=1)[:, ::-1]  # tail[:, i]: terms order[i:]
    ok = (tail <= TAIL * total).all(axis=0)
    first = int(np.argmax(ok)) if ok.any() else rate.size
    cut = float(rate[order[first - 1]]) if first > 0 else 0.0
    low = rate <= cut
    n_c = _count(length, max(cut, 1e-12), COARSE_SAMPLES_PER_PERIOD)
    h_c = length / (n_c - 1)
    t_c = h_c * np.arange(n_c)
    x_lo = ExpSum(e.s[low], e.q[low], e.a[:, low]).uniform(h_c, n_c)
    # |x - x_lo| is at most the tail's amplitudes, decaying: `bound` at every coarse sample,
    # so the best sample less its bound is a value some time of the segment reaches
    if low.all():
        bound = np.zeros((chans, n_c))
    else:
        decay = np.exp(np.multiply.outer(np.minimum(e.s[~low].real, 0.0), t_c))
        bound = amp[:, ~low] @ decay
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
    n_f = max(2, min(_count(h_c, fine, SAMPLES_PER_PERIOD), MAX_GRID // flagged.size + 1))
    h_f = h_c / (n_f - 1)
    starts = h_c * flagged.astype(float)
    xs = np.abs(_dense(e, starts, h_f, n_f)).reshape(chans, -1)
    t = (starts[:, None] + h_f * np.arange(n_f)).ravel()  # sample times, in xs's order
    top = xs.argmax(axis=1)
    values, times = xs[np.arange(chans), top], t[top]
    # local maxima in time order; a run of flagged intervals ends where the next is not flagged
    prev = np.full(xs.shape, -np.inf)
    nxt = np.full(xs.shape, -np.inf)
    prev[:, 1:], nxt[:, :-1] = xs[:, :-1], xs[:, 1:]
    gap = np.flatnonzero(np.diff(flagged) != 1)  # rows followed by a gap
    prev[:, (gap + 1) * n_f] = -np.inf
    nxt[:, gap * n_f + n_f - 1] = -np.inf
    peak = (xs >= prev) & (xs > nxt) & np.repeat(maybe[:, flagged], n_f, axis=1)
    # between samples a maximum exceeds its best sample by at most h^2/8 max|x''|
    slack = (amp * rate**2).sum(axis=1) * h_f**2 / 8.0
    cand = peak & (xs >= (values - slack)[:, None])
    if rivals:
        cand |= peak & (xs >= CANDIDATE_RATIO * values[:, None])
    if cand.sum() > MAX_CANDIDATES * chans:  # keep each channel's best few
        rank = np.argsort(np.argsort(-np.where(cand, xs, -1.0), axis=1), axis=1)
        cand &= rank < MAX_CANDIDATES
    rows, idx = np.nonzero(cand)
    if not rows.size:
        return values, times, none
    val, tc = _refine(
        e, rows, t[idx], np.maximum(t[idx] - h_f, 0.0), np.minimum(t[idx] + h_f, length), length
    )
    for r, v, tt in zip(rows, val, tc, strict=True):
        if v > values[r]:
            values[r], times[r] = v, tt
    return values, times, (rows, val, tc)


#: Elements of one block of the dense pass (bounds memory).
_DENSE_BLOCK = 1 << 20


def _dense(e: ExpSum, starts: Real, step: float, n: int) -> Real:
    """Values on ``starts[i] + j * step``, j < n, shape (C, len(starts), n)."""
    if e.q.any():
        t = starts[:, None] + step * np.arange(n)
        return e(t.ravel()).reshape(e.channels, starts.size, n)
    grid = exp_grid(e.s, step, n)
    out = np.empty((n, starts.size, e.channels))
    per = max(1, _DENSE_BLOCK // (e.channels * max(e.s.size, n)))
    for i in range(0, starts.size, per):
        c = e.a[None] * np.exp(np.multiply.outer(starts[i : i + per], e.s))[:, None, :]
        out[:, i : i + per] = re_matmul(grid, c.reshape(-1, e.s.size)).reshape(n, -1, e.channels)
    return out.transpose(2, 1, 0)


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
