"""Peaks ``max |x(t)|`` of piecewise exponential sums, refined by Newton steps.

Each segment is sampled densely enough to bracket every local extremum: the step follows the
highest frequency among the terms that matter (amplitude above `SIGNIFICANT` of the channel's
total), with log-spaced samples near the segment start for fast decays. The best candidates
are refined with safeguarded Newton steps on the closed-form derivative.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from solver.expsum import ExpSum, Real

#: Samples per period of the highest significant frequency.
SAMPLES_PER_PERIOD = 12
#: Terms below this fraction of a channel's total amplitude do not set the sampling step.
SIGNIFICANT = 1e-9
#: Largest number of samples on one segment (memory and time bound).
MAX_GRID = 400_000
#: Newton iterations at most; they stop earlier at convergence.
NEWTON_STEPS = 30
#: Local maxima within this fraction of the segment's best sample are refined.
CANDIDATE_RATIO = 0.7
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


def grid(e: ExpSum, length: float) -> Real:
    """Local sample times (s) on ``[0, length]`` that bracket every extremum of `e`."""
    if e.s.size == 0:
        return np.array([0.0, length])
    amp = np.abs(e.a) * np.power(max(length, 1.0), e.q)[None, :]
    sig = (amp >= SIGNIFICANT * amp.sum(axis=1, keepdims=True)) & (amp > 0)
    used = sig.any(axis=0)
    if not used.any():
        return np.array([0.0, length])
    w = float(np.abs(e.s.imag[used]).max())
    decay = float(np.abs(e.s.real[used]).max())
    n = int(min(MAX_GRID, max(16, np.ceil(length * w * SAMPLES_PER_PERIOD / (2 * np.pi)) + 1)))
    t = np.linspace(0.0, length, n)
    if decay * length > 10.0:
        near = np.geomspace(1e-4 / decay, min(length, 20.0 / decay), 48)
        t = np.union1d(t, near)
    return t


def _at(e: ExpSum, rows: np.ndarray, t: Real) -> Real:
    """Channel ``rows[i]`` of `e` at local time ``t[i]``."""
    return np.einsum("ik,ki->i", e.a[rows], e.basis(t)).real


def segment_peaks(e: ExpSum, length: float) -> tuple[Real, Real]:
    """Per channel, ``max |x|`` on ``[0, length]`` and its local time (s)."""
    t = grid(e, length)
    x = np.abs(e(t))
    best = x.argmax(axis=1)
    values = x[np.arange(e.channels), best]
    times = t[best]
    rows_l, cand_l, lo_l, hi_l = [], [], [], []
    padded = np.pad(x, ((0, 0), (1, 1)), constant_values=-1.0)
    is_max = (padded[:, 1:-1] >= padded[:, :-2]) & (padded[:, 1:-1] >= padded[:, 2:])
    for c in range(e.channels):
        idx = np.flatnonzero(is_max[c] & (x[c] >= CANDIDATE_RATIO * values[c]) & (x[c] > 0))
        idx = idx[np.argsort(x[c, idx])[::-1][:MAX_CANDIDATES]]
        rows_l.append(np.full(idx.size, c))
        cand_l.append(t[idx])
        lo_l.append(t[np.maximum(idx - 1, 0)])
        hi_l.append(t[np.minimum(idx + 1, t.size - 1)])
    rows = np.concatenate(rows_l).astype(int)
    if rows.size == 0:
        return values, times
    tc, lo, hi = np.concatenate(cand_l), np.concatenate(lo_l), np.concatenate(hi_l)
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
    val = np.abs(_at(e, rows, tc))
    for r, v, tt in zip(rows, val, tc, strict=True):
        if v > values[r]:
            values[r], times[r] = v, tt
    return values, times


def peaks(pieces: Sequence[Piece]) -> tuple[Real, Real]:
    """Per channel, the peak ``max |x(t)|`` over all pieces and its time (s)."""
    channels = pieces[0].outputs.channels
    values, times = np.zeros(channels), np.zeros(channels)
    for p in pieces:
        v, t = segment_peaks(p.outputs, p.length)
        better = v > values
        values[better], times[better] = v[better], p.start + t[better]
    return values, times


def sample(pieces: Sequence[Piece], t: Real) -> Real:
    """Values of every channel at global times `t` (s), shape (channels, len(t))."""
    out = np.zeros((pieces[0].outputs.channels, t.size))
    for k, p in enumerate(pieces):
        last = k == len(pieces) - 1
        m = (t >= p.start) & ((t < p.start + p.length) | last)
        if m.any():
            out[:, m] = p.outputs(t[m] - p.start)
    return out
