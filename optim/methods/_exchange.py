"""The exchange set of sample times that the twin-based methods (ipopt, slp) constrain.

A minimax over a continuous time axis is solved on finitely many samples: at each round's
design, the local maxima of the twin's grid samples within `KEEP` of their channel's peak with
their neighbours, and the verified peak times (and their rivals). The set only grows; each
round's design adds its samples. The samples sit in the slots of one parametric twin
(`Twin.parametric`), so a new round needs new parameters, not a new symbolic function, until
the samples outgrow the slots.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from optim.evaluate import Evaluator, Verified, with_absorber
from optim.twin import Layout, Twin
from solver import channels, closed_form
from solver.expsum import DefectiveError

#: Local maxima of the grid samples at or above this fraction of their channel's peak join
#: the set, with `NEIGHBOURS` grid samples on either side.
KEEP = 0.7
NEIGHBOURS = 2
#: Slots of a new layout per sample of the round that needs it (later rounds add samples).
SPARE = 1.5

T = TypeVar("T")


@dataclass(frozen=True)
class Placed:
    """The current samples in the slots of a parametric twin.

    `fun` is ``(z (3), p) -> [channel values per slot]`` for `layout`; `params` places the
    samples; `used` marks the slots that hold one (the others give 0); `owner` is each slot's
    scenario.
    """

    fun: ca.Function
    layout: Layout
    params: np.ndarray
    used: np.ndarray
    owner: np.ndarray


class Exchange:
    """Sample times per scenario, grown round after round (never shrunk).

    Parameters
    ----------
    ev, twin : Evaluator, Twin
        The problem's evaluator and twin; the channels are the objective and, with a
        stroke limit, the absorber stroke.
    """

    def __init__(self, ev: Evaluator, twin: Twin) -> None:
        p = ev.problem
        self.ev, self.twin = ev, twin
        self.channels = [p.quantity] + (
            ["absorber_stroke"] if p.max_absorber_stroke is not None else []
        )
        grids = [twin.grid(i) for i in range(len(p.scenarios))]
        self.grid_times = [g.global_times() for g in grids]
        # the grid of segment k of scenario i is uniform: (step, count) per segment
        self.uniform = [
            [
                (length / (t.size - 1), t.size)
                for (_, length, _), t in zip(segs, g.ticks, strict=True)
            ]
            for segs, g in zip(twin.bases, grids, strict=True)
        ]
        self.picked = [np.empty(0) for _ in p.scenarios]  # grid samples
        self.peaks = [np.empty(0) for _ in p.scenarios]  # verified peak times
        self._layout: Layout | None = None
        self._fun: ca.Function | None = None
        self._derived: dict[Hashable, Any] = {}
        self._grid_fun: ca.Function | None = None

    def add(self, z: np.ndarray, at: Verified) -> None:
        """Add the local maxima of the grid samples within `KEEP` of their peak at `z` (log of
        the free variables), with `NEIGHBOURS` samples on each side, and the peak times of `at`
        (the verified design at `z`).

        A channel's peak is its scenario's under the ``mean`` aggregate and the worst over
        the scenarios under ``max`` (a scenario far below the worst one adds no sample).
        """
        values = self._screen(z)
        worst = self.ev.problem.aggregate == "max"
        peak = np.max([v.max(axis=1) for v in values], axis=0)  # per channel, over scenarios
        for i, grid in enumerate(self.grid_times):
            keep = np.zeros(grid.size, bool)
            for c, x in enumerate(values[i]):
                high = x >= KEEP * (peak[c] if worst else x.max())
                top = np.flatnonzero(high & _local_max(x))
                for d in range(-NEIGHBOURS, NEIGHBOURS + 1):
                    keep[np.clip(top + d, 0, grid.size - 1)] = True
            self.picked[i] = np.union1d(self.picked[i], grid[keep])
            # every peak time stays: dropping older ones near newer ones lets the rounds cycle
            self.peaks[i] = np.union1d(self.peaks[i], at.times[i])

    def _screen(self, z: np.ndarray) -> list[np.ndarray]:
        """Per scenario, ``|channel|`` on the grid at `z` (channels x samples), from the numpy
        closed form on each segment's uniform grid (a design without one: no sample)."""
        ev = self.ev
        p, j = ev.problem, ev.problem.subsystem
        d = ev.to_design(np.asarray(z, float).reshape(1, -1))[0]
        rows = [channels.channel(j, c) for c in self.channels]
        out = []
        fitted = None
        for i, scn in enumerate(p.scenarios):
            if not closed_form.applies(scn):  # a fitted base motion: the twin's own values
                if fitted is None:
                    fitted = self._twin_grid(d)
                out.append(fitted[i])
                continue
            try:
                segs = closed_form.segments(with_absorber(scn, j, p.built(i, (d[0], d[1], d[2]))))
            except DefectiveError:  # (nearly) repeated modes: only the peak times join
                out.append(np.zeros((len(rows), self.grid_times[i].size)))
                continue
            out.append(
                np.abs(
                    np.concatenate(
                        [
                            seg.outputs.uniform(step, n)[rows]
                            for seg, (step, n) in zip(segs, self.uniform[i], strict=True)
                        ],
                        axis=1,
                    )
                )
            )
        return out

    def _twin_grid(self, d: np.ndarray) -> list[np.ndarray]:
        """Per scenario, ``|channel|`` on the grid of design `d` from the twin (for base
        motions without a closed form, fitted ones)."""
        if self._grid_fun is None:
            grids = [self.twin.grid(i) for i in range(len(self.ev.problem.scenarios))]
            self._grid_fun = self.twin.function(self.channels, grids)
        with np.errstate(divide="ignore"):
            z = np.log(np.asarray(d, float))
        cols = [np.array(v).ravel() for v in self._grid_fun.call([z])]
        edges = np.cumsum([0] + [t.size for t in self.grid_times])
        return [np.abs(np.stack([c[a:b] for c in cols])) for a, b in itertools.pairwise(edges)]

    def place(self) -> Placed:
        """The samples in the slots of the current layout (a larger one when they outgrow
        it: per segment `SPARE` slots per sample, and at least twice the old count, so that
        the layouts, hence the builds of what derives from them, stay few)."""
        samples = [
            self.twin.at(i, np.union1d(a, b))
            for i, (a, b) in enumerate(zip(self.picked, self.peaks, strict=True))
        ]
        need = _flat(self.twin.layout(samples))
        if self._layout is None or (need > _flat(self._layout)).any():
            old = self._layout or tuple(tuple(0 for _ in s.ticks) for s in samples)
            self._layout = tuple(
                tuple(max(int(SPARE * t.size) + 8, 2 * c) for t, c in zip(s.ticks, o, strict=True))
                for s, o in zip(samples, old, strict=True)
            )
            self._fun = self.twin.parametric(self.channels, self._layout)
            self._derived = {}
        assert self._fun is not None
        have = _flat(self._layout)
        used = np.concatenate([np.arange(c) < n for n, c in zip(need, have, strict=True)])
        owner = np.concatenate([np.full(sum(s), i) for i, s in enumerate(self._layout)])
        params = self.twin.parameters(samples, self._layout)
        return Placed(self._fun, self._layout, params, used, owner)

    def derived(self, key: Hashable, build: Callable[[Placed], T], placed: Placed) -> T:
        """What `build` makes of `placed`'s function, kept until the layout changes (a
        method's NLP or linearisation, under its own `key`)."""
        if key not in self._derived:
            self._derived[key] = build(placed)
        out: T = self._derived[key]
        return out


def _local_max(x: np.ndarray) -> np.ndarray:
    """Where the samples `x` are at least their neighbours (the ends against their one)."""
    out = np.ones(x.size, bool)
    out[1:] &= x[1:] >= x[:-1]
    out[:-1] &= x[:-1] >= x[1:]
    return out


def _flat(layout: Layout) -> np.ndarray:
    """Slot counts of every segment of every scenario, in order."""
    return np.array([n for slots in layout for n in slots], dtype=np.int64)
