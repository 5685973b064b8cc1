"""Envelopes: the worst of every peak while one input runs over a range.

A scenario with a `Range` (a load's speed or mass, a subsystem's position) is simulated at
points of the range chosen by a one-dimensional global search, shared by all the peaks (one
simulation gives them all):

1. a grid (uniform in the load's passage time ``1/v`` for a speed, where a train's
   resonances are evenly spaced, else uniform), fine enough for the passage of the slowest
   and longest load to change by `GRID_CYCLES` periods of the fastest frequency that drives
   the response, between `GRID_MIN` and `GRID_MAX` points;
2. screening: between two neighbouring points, a peak can hide where the curve rises into
   the interval and falls out of it; the lines through the neighbouring pairs bound its
   height (times `BOUND_SAFETY`), and every interval whose bound beats the best point of
   some peak by more than `SCREEN_RTOL` is halved, until none does;
3. refinement: around each peak's best points, successive parabolic interpolation (a
   safeguarded step of Brent's method) until the parabola promises no more than
   `ENVELOPE_RTOL` of the value, or the step is below `XTOL` of the range.

At most `ENVELOPE_EVALUATIONS` simulations; `Envelope.converged` says whether both bounds
were met. The worst of a peak is never below a point computed (it is the best of them).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from solver.errors import SolverError
from solver.models import Envelope, Peak, Scenario, SimulationResult, extent
from solver.system import beam_omegas, subsystem_matrices

#: Most simulations one envelope takes.
ENVELOPE_EVALUATIONS = 180
#: Fewest and most points of the first grid.
GRID_MIN, GRID_MAX = 17, 33
#: Periods of the fastest driving frequency the slowest passage may change by between two
#: grid points (a train's resonance is about a period of its passage wide).
GRID_CYCLES = 1.0
#: Screening: an interval is halved while its bound beats a peak's best by this share of it.
SCREEN_RTOL = 1e-4
#: Factor on the height the neighbouring lines allow above an interval's ends.
BOUND_SAFETY = 2.0
#: Refinement: stop when the parabola promises at most this share of the value.
ENVELOPE_RTOL = 1e-10
#: Refinement: smallest step, as a share of the range (in the search's coordinate).
XTOL = 1e-9
#: Most points the refinement places around one peak's best.
REFINE_STEPS = 12


def peak_items(res: SimulationResult) -> list[tuple[str, Peak]]:
    """Every peak of `res`, named by its place (``subsystems[0].acceleration``), in a fixed
    order."""
    out = [("beam.midspan_deflection", res.beam.midspan_deflection)]
    for k, st in enumerate(res.beam.stations):
        out += [(f"beam.stations[{k}].deflection", st.deflection)]
        out += [(f"beam.stations[{k}].acceleration", st.acceleration)]
    for j, sub in enumerate(res.subsystems):
        out += [(f"subsystems[{j}].{name}", pk) for name, pk in sub.peaks if pk is not None]
        out += [
            (f"subsystems[{j}].absorbers[{i}].stroke", a.stroke)
            for i, a in enumerate(sub.absorbers)
        ]
    out += [(f"beam_absorbers[{i}].stroke", ab.stroke) for i, ab in enumerate(res.beam_absorbers)]
    return out


def with_peaks(res: SimulationResult, peaks: dict[str, Peak]) -> SimulationResult:
    """`res` with each peak named in `peaks` (as `peak_items` names it) replaced."""
    beam = res.beam.model_copy(
        update={
            "midspan_deflection": peaks.get("beam.midspan_deflection", res.beam.midspan_deflection),
            "stations": [
                st.model_copy(
                    update={
                        q: peaks.get(f"beam.stations[{k}].{q}", getattr(st, q))
                        for q in ("deflection", "acceleration")
                    }
                )
                for k, st in enumerate(res.beam.stations)
            ],
        }
    )
    subs = [
        sub.model_copy(
            update={
                "peaks": sub.peaks.model_copy(
                    update={
                        name: peaks.get(f"subsystems[{j}].{name}", pk)
                        for name, pk in sub.peaks
                        if pk is not None
                    }
                ),
                "absorbers": [
                    a.model_copy(
                        update={
                            "stroke": peaks.get(f"subsystems[{j}].absorbers[{i}].stroke", a.stroke)
                        }
                    )
                    for i, a in enumerate(sub.absorbers)
                ],
            }
        )
        for j, sub in enumerate(res.subsystems)
    ]
    tmds = [
        ab.model_copy(update={"stroke": peaks.get(f"beam_absorbers[{i}].stroke", ab.stroke)})
        for i, ab in enumerate(res.beam_absorbers)
    ]
    return res.model_copy(update={"beam": beam, "subsystems": subs, "beam_absorbers": tmds})


class Search:
    """A one-dimensional search for the maxima of a vector function `fn` of one input x on
    ``[lo, hi]``: the points computed so far, in the search's coordinate u (``1/x`` when
    `inverse`, as for a speed). `fn` gives the values at x and what else it computed."""

    def __init__(
        self,
        fn: Callable[[float], tuple[np.ndarray, Any]],
        lo: float,
        hi: float,
        inverse: bool,
        budget: int = ENVELOPE_EVALUATIONS,
    ) -> None:
        self.fn, self.inverse, self.budget = fn, inverse, budget
        self.lo, self.hi = sorted(self._u(x) for x in (lo, hi))
        self._ends = {self._u(lo): lo, self._u(hi): hi}  # (1 / (1 / x) may miss x)
        self._span = (lo, hi)
        self.payloads: dict[float, Any] = {}
        self.rows: dict[float, np.ndarray] = {}

    def _u(self, x: float) -> float:
        return 1.0 / x if self.inverse else x

    def x(self, u: float) -> float:
        """The input at coordinate u (the range's ends exactly, never beyond them)."""
        if u in self._ends:
            return self._ends[u]
        lo, hi = self._span
        return min(max(1.0 / u if self.inverse else u, lo), hi)

    @property
    def count(self) -> int:
        return len(self.rows)

    @property
    def spent(self) -> bool:
        return self.count >= self.budget

    def add(self, us: list[float]) -> None:
        """Evaluate at each new u, as long as evaluations are left."""
        for u in us:
            u = min(max(u, self.lo), self.hi)
            if u in self.rows or self.spent:
                continue
            self.rows[u], self.payloads[u] = self.fn(self.x(u))

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """Sorted u and the values there, (points,) and (points, values)."""
        u = np.array(sorted(self.rows))
        return u, np.array([self.rows[x] for x in u])

    def best(self, c: int) -> tuple[float, float, Any]:
        """Where value c is largest: ``(x, value, payload)``."""
        u = max(self.rows, key=lambda k: self.rows[k][c])
        return self.x(u), float(self.rows[u][c]), self.payloads[u]


def maximise(
    fn: Callable[[float], tuple[np.ndarray, Any]],
    lo: float,
    hi: float,
    *,
    inverse: bool,
    points: int = GRID_MIN,
    budget: int = ENVELOPE_EVALUATIONS,
) -> Search:
    """The search of the module's 1. to 3. for every value of `fn` on ``[lo, hi]`` from a
    grid of `points`, within `budget` evaluations."""
    search = Search(fn, lo, hi, inverse, budget)
    search.add(np.linspace(search.lo, search.hi, points).tolist())
    _screen(search)
    _refine(search)
    _screen(search)  # the refined bests may have raised the bar of no interval; check again
    return search


def grid_points(scn: Scenario, name: str) -> int:
    """Points of the first grid over the range of input `name` (the module's 1.)."""
    rng = dict(scn.ranges)[name]
    if not name.endswith(".speed"):
        return GRID_MIN
    fast = float(beam_omegas(scn)[0])
    for sub in scn.subsystems:
        fast = max(fast, float(np.abs(np.linalg.eigvals(subsystem_matrices(sub).A)).max()))
    index = int(name.split("[")[1].split("]")[0])
    travel = scn.beam.length + extent(scn.loads[index])
    cycles = fast / (2 * math.pi) * travel * (1 / rng.min - 1 / rng.max) / GRID_CYCLES
    return min(max(GRID_MIN, math.ceil(cycles) + 1), GRID_MAX)


def _bounds(u: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per interval and peak, a bound on the peak inside the interval (see the module's 2.):
    (points - 1, peaks)."""
    h = np.diff(u)[:, None]
    s = np.diff(f, axis=0) / h
    left = np.vstack([-s[1:2], s[:-1]]) if len(s) > 1 else -s
    right = np.vstack([s[1:], -s[-2:-1]]) if len(s) > 1 else -s
    top = np.maximum(f[:-1], f[1:])
    rising_falling = (left > 0) & (right < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip((f[1:] - f[:-1] - right * h) / (left - right), 0.0, h)
    cross = np.where(rising_falling, f[:-1] + left * t, top)
    return top + BOUND_SAFETY * np.maximum(cross - top, 0.0)


def _screen(search: Search) -> None:
    """Halve every interval whose bound beats a peak's best (the module's 2.)."""
    while not search.spent:
        u, f = search.table()
        best = f.max(axis=0)
        over = (_bounds(u, f) > best * (1 + SCREEN_RTOL)).any(axis=1)
        wide = np.diff(u) > XTOL * (search.hi - search.lo)
        pick = np.flatnonzero(over & wide)
        if pick.size == 0:
            return
        search.add(((u[pick] + u[pick + 1]) / 2).tolist())


def _vertex(a: float, b: float, c: float, fa: float, fb: float, fc: float) -> float | None:
    """Abscissa of the parabola through three points (None: they are collinear)."""
    p = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
    q = (b - a) * (fb - fc) - (b - c) * (fb - fa)
    return None if q == 0 else b - 0.5 * p / q


def _step(u: np.ndarray, f: np.ndarray, k: int, xtol: float) -> float | None:
    """The next point refining a local maximum at u[k] of f (None: refined)."""
    if k == 0 or k == len(u) - 1:
        return None  # a range end: its value is exact
    a, b, c = u[k - 1 : k + 2]
    fa, fb, fc = f[k - 1 : k + 2]
    if c - a <= 2 * xtol:
        return None
    x = _vertex(a, b, c, fa, fb, fc)
    if x is None or not a < x < c:
        x = (a + b) / 2 if b - a > c - b else (b + c) / 2
    elif _parabola(a, b, c, fa, fb, fc, x) - fb <= ENVELOPE_RTOL * abs(fb):
        return None
    if abs(x - b) < xtol:  # too close to b: step into the larger side
        x = b + (xtol if c - b > b - a else -xtol)
    return float(x)


def _parabola(a: float, b: float, c: float, fa: float, fb: float, fc: float, x: float) -> float:
    """The parabola through the three points, at x."""
    la = (x - b) * (x - c) / ((a - b) * (a - c))
    lb = (x - a) * (x - c) / ((b - a) * (b - c))
    lc = (x - a) * (x - b) / ((c - a) * (c - b))
    return fa * la + fb * lb + fc * lc


def _refine(search: Search) -> None:
    """Refine every peak's best point, and its runners-up within the screening margin (the
    module's 3.); the steps of all peaks are computed together."""
    xtol = XTOL * (search.hi - search.lo)
    for _ in range(REFINE_STEPS):
        u, f = search.table()
        best = f.max(axis=0)
        steps: set[float] = set()
        for c in range(f.shape[1]):
            col = f[:, c]
            if np.ptp(col) <= ENVELOPE_RTOL * best[c]:
                continue  # flat along the range (the beam's peaks along a mount's position)
            left, right = col[1:-1] - col[:-2], col[1:-1] - col[2:]
            inner = np.flatnonzero((left >= 0) & (right >= 0) & ((left > 0) | (right > 0))) + 1
            for k in inner[col[inner] >= best[c] * (1 - SCREEN_RTOL)]:
                x = _step(u, col, int(k), xtol)
                if x is not None:
                    steps.add(x)
        if not steps or search.spent:
            return
        search.add(sorted(steps))


def envelope(scn: Scenario, run: Callable[[Scenario], SimulationResult]) -> SimulationResult:
    """The worst of every peak of `scn` over its one range, each with `Peak.at`, and the
    `Envelope`; `run` simulates `scn` at one point of the range."""
    ((name, rng),) = scn.ranges

    def fn(x: float) -> tuple[np.ndarray, SimulationResult]:
        res = run(scn.at({name: x}))
        return np.array([pk.value for _, pk in peak_items(res)]), res

    search = maximise(
        fn, rng.min, rng.max, inverse=name.endswith(".speed"), points=grid_points(scn, name)
    )
    u, f = search.table()
    if not np.isfinite(f).all():
        raise SolverError(f"`{name}`: a peak is not finite at a point of the range")
    xs = [search.x(float(x)) for x in u]
    order = np.argsort(xs)
    names = [n for n, _ in peak_items(search.payloads[float(u[0])])]
    worst: dict[str, Peak] = {}
    for c, n in enumerate(names):
        at, _, res = search.best(c)
        worst[n] = dict(peak_items(res))[n].model_copy(update={"at": at})
    out = with_peaks(search.best(0)[2], worst)
    env = Envelope(
        variable=name,
        unit={"speed": "m/s", "mass": "kg"}.get(name.rsplit(".", 1)[1], "m"),
        min=rng.min,
        max=rng.max,
        values=[xs[k] for k in order],
        peaks={n: f[order, c].tolist() for c, n in enumerate(names)},
        converged=not search.spent,
    )
    results = list(search.payloads.values())
    info = out.solver.model_copy(update={"wall_time": sum(r.solver.wall_time for r in results)})
    duration = max(r.duration for r in results)
    return out.model_copy(update={"envelope": env, "duration": duration, "solver": info})
