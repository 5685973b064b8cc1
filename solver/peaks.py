"""Peaks ``max |x(t)|`` of piecewise exponential sums, refined by Newton steps.

On each segment the terms of a channel split at a cut frequency into a low part, sampled on a
coarse grid that brackets its extrema, and a high tail whose size is bounded term by term.
Only the intervals where the coarse samples plus the bounds could reach the best value found
are sampled again, densely enough for every significant term; the best local maxima there are
refined with safeguarded Newton steps on the closed-form derivative. The result is the same as
a dense scan at a fraction of its cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from solver.expsum import ExpSum, Real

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
#: Local maxima of dense samples within this fraction of the best are refined.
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


def _local_maxima(x: Real) -> np.ndarray:
    """Mask of samples not below either neighbour, ends included, for each row."""
    out = np.ones(x.shape, bool)
    out[:, 1:] &= x[:, 1:] >= x[:, :-1]
    out[:, :-1] &= x[:, :-1] >= x[:, 1:]
    return out


def _refine(
    e: ExpSum, rows: np.ndarray, tc: Real, lo: Real, hi: Real, length: float
) -> tuple[Real, Real]:
    """Safeguarded Newton steps on ``x' = 0`` from ``tc`` within ``[lo, hi]``; |x| and times."""
    d1 = e.derivative()
    d2 = d1.derivative()
    for _ in range(NEWTON_STEPS):
        g, h = _at(d1, rows, tc), _at(d2, rows, tc)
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


def _segment(e: ExpSum, length: float) -> tuple[Real, Real, tuple[np.ndarray, Real, Real]]:
    """Peaks per channel, and every refined contender: (channel, value, local time) arrays."""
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
    lo_part = ExpSum(e.s[low], e.q[low], e.a[:, low])
    hi_part = ExpSum(e.s[~low], e.q[~low], e.a[:, ~low])
    x_lo = lo_part.uniform(h_c, n_c)
    x = np.abs(x_lo + hi_part.uniform(h_c, n_c)) if hi_part.s.size else np.abs(x_lo)
    best = x.max(axis=1)
    # |x| <= |x_lo| + bound on each interval: x_lo deviates from its chord by at most
    # h^2/8 max|x_lo''|, and the tail by the sum of its amplitudes, decaying from the left end
    curv = (amp[:, low] * rate[low] ** 2).sum(axis=1) * h_c**2 / 8.0
    decay = np.exp(np.multiply.outer(np.minimum(e.s[~low].real, 0.0), t_c[:-1]))
    bound = amp[:, ~low] @ decay if hi_part.s.size else np.zeros((chans, n_c - 1))
    chord = np.maximum(np.abs(x_lo[:, :-1]), np.abs(x_lo[:, 1:]))
    upper = chord + curv[:, None] + bound
    maybe = upper >= best[:, None]

    # dense pass, shared by all channels, on the intervals where any channel may peak
    n_f = _count(h_c, fine, SAMPLES_PER_PERIOD)
    rows_l, tc_l, lo_l, hi_l = [], [], [], []
    for a, b in _runs(maybe.any(axis=0)):
        count = min(MAX_GRID, (b - a) * (n_f - 1) + 1)
        step = (b - a) * h_c / (count - 1)
        t = a * h_c + step * np.arange(count)
        xs = np.abs(e.uniform(step, count, a * h_c))
        top = xs.argmax(axis=1)
        here = xs[np.arange(chans), top]
        better = here > values
        values[better], times[better] = here[better], t[top[better]]
        cand = (
            _local_maxima(xs)
            & (xs >= CANDIDATE_RATIO * here[:, None])
            & maybe[:, np.clip((t / h_c).astype(int), a, b - 1)]
        )
        if cand.sum() > MAX_CANDIDATES * chans:  # keep each channel's best few
            rank = np.argsort(np.argsort(-np.where(cand, xs, -1.0), axis=1), axis=1)
            cand &= rank < MAX_CANDIDATES
        rows, idx = np.nonzero(cand)
        rows_l.append(rows)
        tc_l.append(t[idx])
        lo_l.append(t[np.maximum(idx - 1, 0)])
        hi_l.append(t[np.minimum(idx + 1, count - 1)])
    rows = np.concatenate(rows_l).astype(int)
    if not rows.size:
        return values, times, none
    val, tc = _refine(
        e, rows, np.concatenate(tc_l), np.concatenate(lo_l), np.concatenate(hi_l), length
    )
    for r, v, tt in zip(rows, val, tc, strict=True):
        if v > values[r]:
            values[r], times[r] = v, tt
    return values, times, (rows, val, tc)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True in `mask` as sample ranges ``(first, last + 1)`` of the intervals."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(s), int(t)) for s, t in zip(starts, ends, strict=True)]


def peaks(pieces: Sequence[Piece]) -> tuple[Real, Real]:
    """Per channel, the peak ``max |x(t)|`` over all pieces and its time (s)."""
    values, times, _ = peaks_and_contenders(pieces)
    return values, times


def peaks_and_contenders(pieces: Sequence[Piece]) -> tuple[Real, Real, list[Real]]:
    """Peaks and times per channel, and per channel the times (s) of every local maximum that
    came within `CANDIDATE_RATIO` of its segment's best: the peak's rivals."""
    channels = pieces[0].outputs.channels
    values, times = np.zeros(channels), np.zeros(channels)
    rivals: list[list[Real]] = [[] for _ in range(channels)]
    for p in pieces:
        v, t, (rows, _, tc) = _segment(p.outputs, p.length)
        better = v > values
        values[better], times[better] = v[better], p.start + t[better]
        for c in range(channels):
            rivals[c].append(p.start + tc[rows == c])
    return values, times, [np.concatenate(r) for r in rivals]


def sample(pieces: Sequence[Piece], t: Real) -> Real:
    """Values of every channel at global times `t` (s), shape (channels, len(t))."""
    out = np.zeros((pieces[0].outputs.channels, t.size))
    for k, p in enumerate(pieces):
        last = k == len(pieces) - 1
        m = (t >= p.start) & ((t < p.start + p.length) | last)
        if m.any():
            out[:, m] = p.outputs(t[m] - p.start)
    return out
