"""Objective evaluation shared by every method: batched screening, full accuracy, budgets."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import NoReturn, cast

import numpy as np
from numpy.typing import NDArray

from optim.errors import OptimError
from optim.problem import (
    BeamAbsorberRef,
    DesignProblem,
    HistoryPoint,
    Quantity,
    ScenarioValue,
    StationObjective,
    log_box,
)
from solver import Absorber, Scenario, channels, closed_form, simulate
from solver.batch import batch_peaks
from solver.closed_form import Segment
from solver.expsum import DefectiveError, ExpSum
from solver.integrate import TimeLimitError, deadline, stop_asked
from solver.peaks import peaks_and_contenders

Real = NDArray[np.float64]


@dataclass(frozen=True)
class SharedStudy:
    """One share of a global search spread over processes or machines on one optuna study.

    Parameters
    ----------
    storage : str
        SQLAlchemy URL of the optuna storage every share reaches (PostgreSQL for
        several machines).
    name : str
        Study name, the same for every share of one search.
    shard : int
        This share's index in ``0 .. shards - 1``.
    shards : int
        Number of shares; each runs its part of the trial budget.
    """

    storage: str
    name: str
    shard: int = 0
    shards: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.shard < self.shards:
            raise OptimError(f"`shard` must be in [0, {self.shards}), got {self.shard}")


#: Relative accuracy of a batched screen against the full-accuracy value (`batch_peaks`):
#: a screened design this close to the best verified one is verified too.
SCREEN_ACCURACY = 1e-6

#: Progress callback: ``(evaluations, best objective so far)``; returning True asks to stop.
Progress = Callable[[int, float], bool | None]


class Stop(Exception):  # noqa: N818 (a signal, not an error)
    """Raised inside a method when the budget is spent or a stop was asked."""


class ShareSpent(Stop):
    """Raised when the current `Evaluator.share` of the budget is spent (not the budget)."""


#: A design: mass (kg), stiffness (N/m), damping (N s/m) of each tuned absorber in turn.
Design = tuple[float, ...]

#: Relative excess of a limit that still counts as met.
LIMIT_RTOL = 1e-9


@dataclass(frozen=True)
class Verified:
    """Full-accuracy values of one design over the problem's scenarios.

    `excess` is the largest relative excess over the problem's limits (stroke, station
    acceleration, total absorber mass): ``value / limit - 1``, at most 0 when every limit is
    met (-1 with no limit).
    """

    design: Design
    objective: float
    stroke: float
    scenarios: list[ScenarioValue]
    times: list[list[float]]  # per scenario: times of the objective and limits' peaks, rivals
    excess: float = -1.0

    @property
    def mass(self) -> float:
        """The tuned absorbers' mass in all, kg."""
        return float(sum(self.design[0::3]))

    def feasible(self) -> bool:
        """Whether every limit is met (within `LIMIT_RTOL`)."""
        return self.excess <= LIMIT_RTOL

    def violation(self) -> float:
        """How far the worst limit is exceeded, relative (0 when feasible)."""
        return max(0.0, self.excess)


def with_absorber(scn: Scenario, j: int, design: Design | None) -> Scenario:
    """`scn` with subsystem j's absorber the design ``(mass, stiffness, damping)`` (None: no
    absorber): `Scenario.with_absorber` for the optimisers' designs."""
    return scn.with_absorber(j, None if design is None else absorber(design))


def absorber(design: Design | NDArray[np.floating]) -> Absorber:
    """The absorber of a design ``(mass kg, stiffness N/m, damping N s/m)``."""
    m, k, c = (float(x) for x in design)
    return Absorber(mass=m, stiffness=k, damping=c)


def absorbers(design: Design | NDArray[np.floating]) -> list[Absorber]:
    """The tuned absorbers of a design, in `DesignProblem.tuned` order."""
    d = tuple(float(x) for x in np.asarray(design, float).ravel())
    return [absorber(d[i : i + 3]) for i in range(0, len(d), 3)]


def place(problem: DesignProblem, i: int, design: Design | None) -> Scenario:
    """Scenario i of `problem` with its tuned absorbers set to `design` (None: without them,
    the bare structure); a v1 problem's design is built with the scenario's factors."""
    scn = problem.scenarios[i]
    if not problem.general:
        return with_absorber(scn, problem.subsystem, problem.built(i, design))
    parts = None if design is None else absorbers(design)
    subs = [list(s.fitted) for s in scn.subsystems]
    tmds = list(scn.beam_absorbers)
    drop_subs: set[tuple[int, int]] = set()
    drop_tmds: set[int] = set()
    # absorbers in index order, so that each one added past a subsystem's lands at its index
    order = sorted(
        range(len(problem.tuned)), key=lambda n: getattr(problem.tuned[n], "absorber", 0)
    )
    for n in order:
        ref = problem.tuned[n]
        if isinstance(ref, BeamAbsorberRef):
            if parts is None:
                drop_tmds.add(ref.beam_absorber)
            else:
                a = parts[n]
                tmds[ref.beam_absorber] = tmds[ref.beam_absorber].model_copy(
                    update={"mass": a.mass, "stiffness": a.stiffness, "damping": a.damping}
                )
            continue
        fitted = subs[ref.subsystem]
        if parts is None:
            drop_subs.add((ref.subsystem, ref.absorber))
        elif ref.absorber < len(fitted):
            fitted[ref.absorber] = parts[n]
        else:
            fitted.append(parts[n])
    new_subs = []
    for j, (sub, fitted) in enumerate(zip(scn.subsystems, subs, strict=True)):
        kept = [a for i, a in enumerate(fitted) if (j, i) not in drop_subs]
        one = len(kept) == 1
        new_subs.append(
            sub.model_copy(
                update={
                    "absorber": kept[0] if one else None,
                    "absorbers": kept if len(kept) > 1 else None,
                }
            )
        )
    kept_tmds = [t for i, t in enumerate(tmds) if i not in drop_tmds]
    return scn.model_copy(update={"subsystems": new_subs, "beam_absorbers": kept_tmds})


@dataclass(frozen=True)
class Targets:
    """The channels a design is judged on in one placed scenario: the objective, the tuned
    absorbers' strokes and (with `max_station_acceleration`) every station's acceleration."""

    objective: int
    strokes: list[int]
    accelerations: list[int]

    @classmethod
    def of(cls, problem: DesignProblem, scn: Scenario, placed: bool) -> Targets:
        """The targets in `scn`, which holds the tuned absorbers when `placed`."""
        J, S = len(scn.subsystems), len(scn.stations)
        o = problem.objective
        if isinstance(o, StationObjective):
            obj = channels.station(J, o.station, o.quantity)
        else:
            obj = channels.channel(problem.subsystem, o)
        strokes = []
        if placed:
            per_sub = channels.absorber_strokes(scn)
            for ref in problem.tuned:
                if isinstance(ref, BeamAbsorberRef):
                    strokes.append(channels.beam_absorber(J, S, ref.beam_absorber))
                else:
                    strokes.append(per_sub[ref.subsystem][ref.absorber])
        acc = []
        if problem.max_station_acceleration is not None:
            acc = [channels.station(J, k, "acceleration") for k in range(S)]
        return cls(obj, strokes, acc)

    @property
    def limited(self) -> list[int]:
        """Channels under a limit, strokes first."""
        return [*self.strokes, *self.accelerations]


@dataclass
class Evaluator:
    """Evaluates designs of `problem`, counting them against its budgets.

    Designs are physical ``(mass, stiffness, damping)`` of each tuned absorber in turn; methods
    search ``z = log(design)`` over the free variables (`to_design`, `to_z`). Every call
    counts each design once.
    """

    problem: DesignProblem
    progress: Progress | None = None
    study: SharedStudy | None = None
    evaluations: int = 0
    best: float = float("inf")
    history: list[HistoryPoint] = field(default_factory=list)
    started: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        lo, hi, free = log_box(self.problem)
        self.lo, self.hi, self.free = np.array(lo), np.array(hi), np.array(free)
        self.fixed = np.exp(self.lo)  # value of fixed variables (lo == hi)
        self._cache: dict[Design, Verified] = {}
        self._least: float | None = None  # least excess screened while none is feasible
        self._share: tuple[int | None, float] | None = None  # (evaluations end, deadline)

    # --- coordinates -------------------------------------------------------------------
    @property
    def dim(self) -> int:
        """Number of free variables."""
        return int(self.free.sum())

    def to_design(self, z: NDArray[np.floating]) -> Real:
        """Physical designs (n, 3 x tuned) from log coordinates of the free variables
        (n, dim)."""
        z = np.atleast_2d(np.asarray(z, float))
        out = np.tile(self.fixed, (z.shape[0], 1))
        out[:, self.free] = np.exp(np.clip(z, self.lo[self.free], self.hi[self.free]))
        return out

    def full_log(self, z: NDArray[np.floating]) -> Real:
        """Every log parameter from the free ones (fixed ones from the bounds)."""
        out = self.lo.copy()
        out[self.free] = z
        return out

    def to_z(self, design: NDArray[np.floating]) -> Real:
        """Log coordinates of the free variables of physical designs (n, 3 x tuned)."""
        d = np.atleast_2d(np.asarray(design, float))
        return np.clip(np.log(d[:, self.free]), self.lo[self.free], self.hi[self.free])

    @contextmanager
    def fixing(self, index: int, value: float) -> Iterator[None]:
        """Within the block, variable `index` (0 mass, 1 stiffness, 2 damping of the first
        tuned absorber, 3 the second's mass ...) is fixed."""
        saved = self.lo.copy(), self.hi.copy(), self.free.copy(), self.fixed.copy()
        self.lo[index] = self.hi[index] = math.log(value)
        self.free[index] = False
        self.fixed[index] = value
        try:
            yield
        finally:
            self.lo, self.hi, self.free, self.fixed = saved

    @property
    def verified(self) -> list[Verified]:
        """Every design verified so far."""
        return list(self._cache.values())

    # --- budgets -----------------------------------------------------------------------
    @property
    def elapsed(self) -> float:
        """Wall time since the evaluator was made, s."""
        return time.perf_counter() - self.started

    def seconds_left(self) -> float:
        """Wall time left, s: of the problem's `time_limit` or of the current `share`."""
        left = self.problem.time_limit - self.elapsed
        if self._share is not None:
            left = min(left, self._share[1] - time.perf_counter())
        return max(0.0, left)

    def left(self) -> int | None:
        """Evaluations left (None: no evaluation budget): the problem's or the `share`'s."""
        cap = self.problem.max_evaluations
        out = None if cap is None else max(0, cap - self.evaluations)
        if self._share is not None and self._share[0] is not None:
            local = max(0, self._share[0] - self.evaluations)
            out = local if out is None else min(out, local)
        return out

    @contextmanager
    def share(self, fraction: float) -> Iterator[None]:
        """Within the block, spend at most `fraction` of what is left of both budgets.

        Its end raises `ShareSpent` (a `Stop`) where the budget's end would raise `Stop`, so
        that a method splitting its work (pareto: one share per mass) ends one part only.
        """
        left = self.left()
        end = None if left is None else self.evaluations + max(1, int(fraction * left))
        saved = self._share
        self._share = (end, time.perf_counter() + fraction * self.seconds_left())
        try:
            yield
        finally:
            self._share = saved

    def out_of_budget(self) -> NoReturn:
        """Raise the end of the binding budget: `ShareSpent` within a tighter share, else `Stop`."""
        cap = self.problem.max_evaluations
        own = None if cap is None else max(0, cap - self.evaluations)
        left = self.left()
        if self._share is not None and (own is None or (left is not None and left < own)):
            raise ShareSpent("share of the budget spent")
        raise Stop("budget exhausted")

    def _count(self, n: int, best: Verified | None = None) -> None:
        """Count `n` evaluations; `best`, a verified design, joins the history if it is the
        best feasible one so far. Raises `Stop` at the budget's end or on request."""
        self.evaluations += n
        if best is not None and best.feasible():
            if best.objective < self.best:
                self.best = best.objective
                self.history.append(
                    HistoryPoint(evaluations=self.evaluations, objective=best.objective)
                )
        if self.progress is not None and self.progress(self.evaluations, self.best):
            raise Stop("stopped on request")
        cap = self.problem.max_evaluations
        if self.elapsed >= self.problem.time_limit or (cap is not None and self.evaluations >= cap):
            raise Stop("budget exhausted")
        if self._share is not None and (self.left() == 0 or self.seconds_left() <= 0.0):
            raise ShareSpent("share of the budget spent")

    def count(self, n: int) -> None:
        """Count `n` evaluations made elsewhere (the casadi twin); may raise `Stop`."""
        self._count(n)

    def poll(self) -> None:
        """Raise `Stop` when the caller asks the run to stop (`solver.integrate.stop_when`):
        the methods call it between steps that are no evaluation (an optuna ask, which takes
        milliseconds once the study has thousands of trials)."""
        if stop_asked():
            raise Stop("stopped on request")

    # --- evaluation --------------------------------------------------------------------
    def screen(self, designs: NDArray[np.floating]) -> tuple[Real, Real]:
        """Objective and excess over the limits (`Verified.excess`) of designs (n, 3 x tuned):
        batched and about 1e-5 accurate on a v1 problem, each design's simulation on a
        general one.

        Designs beyond the evaluation budget are not evaluated (objective and excess inf),
        and the budget's end raises `Stop` as usual.
        """
        p = self.problem
        full = np.asarray(designs, float)
        left = self.left()
        d = full if left is None or left >= full.shape[0] else full[:left]
        with self._bounded():
            if p.general:
                done = [self._full(x) for x in d]
                obj = np.array([v.objective for v in done])
                excess = np.array([v.excess for v in done])
            else:
                obj, excess = self._batched(d)
        if d.shape[0] < full.shape[0]:
            pad = np.full(full.shape[0] - d.shape[0], np.inf)
            obj, excess = np.r_[obj, pad], np.r_[excess, pad]
        self._count(d.shape[0], self._screened_best(d, obj[: d.shape[0]], excess[: d.shape[0]]))
        return obj, excess

    def _batched(self, d: Real) -> tuple[Real, Real]:
        """`screen` of a v1 problem: `solver.batch.batch_peaks` on every scenario."""
        p = self.problem
        per_obj, per_stroke = [], []
        for i, scn in enumerate(p.scenarios):
            peaks = batch_peaks(
                scn,
                d * np.array(p.factors(i)),
                p.subsystem,
                quantities=[cast(Quantity, p.quantity), "absorber_stroke"],
            )
            per_obj.append(peaks[p.quantity])
            per_stroke.append(peaks["absorber_stroke"])
        obj = np.max(per_obj, axis=0) if p.aggregate == "max" else np.mean(per_obj, axis=0)
        limit = p.max_absorber_stroke
        stroke = np.max(per_stroke, axis=0)
        excess = np.full(stroke.shape, -1.0) if limit is None else stroke / limit - 1.0
        return obj, excess

    def _screened_best(self, d: Real, obj: Real, excess: Real) -> Verified | None:
        """The screen's best design verified at full accuracy, when it may beat the history's
        best (or, while nothing is feasible, exceed the limits least); None otherwise.

        Every value in the history is then a verified design's, and every way a search ends
        can report the best design it saw: the screened designs stay in `verified`. The
        verification is the design's own evaluation, not counted again; it keeps the call's
        deadline, not the search budget's, which the screen itself may have spent.
        """
        ok = self.feasible_mask(excess) & np.isfinite(obj)
        if ok.any():
            i = int(np.argmin(np.where(ok, obj, np.inf)))
            if not obj[i] < self.best * (1 + SCREEN_ACCURACY):
                return None
        elif not np.isfinite(self.best) and (np.isfinite(excess) & (excess > 0)).any():
            i = int(np.nanargmin(np.where(np.isfinite(excess), excess, np.nan)))
            if self._least is not None and self._least <= excess[i]:
                return None
            self._least = float(excess[i])
        else:
            return None
        try:
            return self._full(d[i])
        except TimeLimitError:  # beyond the call's deadline: the search goes on without it
            return None

    @staticmethod
    def feasible_mask(excess: Real) -> NDArray[np.bool_]:
        """Which screened excesses (`screen`) meet every limit."""
        return np.asarray(excess) <= 0.0

    @contextmanager
    def _bounded(self) -> Iterator[None]:
        """Time integrations end with the time budget; their end is the budget's `Stop`."""
        try:
            with deadline(self.seconds_left()):
                yield
        except TimeLimitError as exc:
            raise Stop(f"budget exhausted in a time integration ({exc})") from exc

    def verify(self, design: NDArray[np.floating] | Design) -> Verified:
        """Full-accuracy objective of one design (`solver.simulate` on every scenario)."""
        key = _key(design)
        if key in self._cache:
            return self._cache[key]
        with self._bounded():
            res = self._full(key)
        self._count(1, res)
        return res

    def _full(self, design: NDArray[np.floating] | Design) -> Verified:
        """`evaluate` of one design, kept in `verified` (not counted: see `verify`)."""
        key = _key(design)
        if key not in self._cache:
            self._cache[key] = evaluate(self.problem, key)
        return self._cache[key]


def _key(design: NDArray[np.floating] | Design) -> Design:
    return tuple(float(x) for x in np.asarray(design, float).ravel())


def evaluate(problem: DesignProblem, design: Design | None) -> Verified:
    """Full-accuracy values of `design` (None: no absorber) over `problem`'s scenarios."""
    return evaluate_all(problem, [design])[0]


def evaluate_all(problem: DesignProblem, designs: list[Design | None]) -> list[Verified]:
    """`evaluate` of each design, scenario by scenario: the designs on one beam follow each
    other, so that a moving-mass beam's kept motion (`solver.collocation`) serves them all
    (put None first: the bare subsystem's pass is the one every design can use)."""
    values: list[list[ScenarioValue]] = [[] for _ in designs]
    times: list[list[list[float]]] = [[] for _ in designs]
    limits = problem.max_absorber_stroke, problem.max_station_acceleration
    excess = [
        -1.0
        if d is None or problem.max_total_absorber_mass is None
        else sum(d[0::3]) / problem.max_total_absorber_mass - 1.0
        for d in designs
    ]
    for k in range(len(problem.scenarios)):
        for i, design in enumerate(designs):
            s = place(problem, k, design)
            tg = Targets.of(problem, s, design is not None)
            # a general problem's targets alone are searched (a 20-mode scenario's stations
            # and midspan would cost 20 x); a v1 problem keeps every channel's search, whose
            # rivals (they depend on the channels searched together) seed the twin's samples
            v, t, rivals = _peaks(s, [tg.objective, *tg.limited] if problem.general else None)
            strokes = [float(v[c]) for c in tg.strokes]
            stroke = max(strokes, default=0.0)
            acc = max((float(v[c]) for c in tg.accelerations), default=None)
            ts = []
            for c in (tg.objective, *tg.limited):
                ts += [float(t[c]), *rivals[c]]
            times[i].append(ts)
            for value, limit in ((stroke, limits[0]), (acc, limits[1])):
                if limit is not None and value is not None:
                    excess[i] = max(excess[i], value / limit - 1.0)
            values[i].append(
                ScenarioValue(
                    objective=float(v[tg.objective]),
                    absorber_stroke=stroke,
                    station_acceleration=acc,
                )
            )
    out = []
    for design, vals, at, ex in zip(designs, values, times, excess, strict=True):
        objs = [v.objective for v in vals]
        agg = max(objs) if problem.aggregate == "max" else float(np.mean(objs))
        stroke = max(v.absorber_stroke for v in vals)
        d = (0.0,) * (3 * len(problem.tuned)) if design is None else design
        out.append(Verified(d, float(agg), float(stroke), vals, at, float(ex)))
    return out


def _peaks(scn: Scenario, rows: list[int] | None) -> tuple[Real, Real, list[list[float]]]:
    """The peaks of channels `rows` (None: all; the others 0) and their times, s, and the
    rivals' times: the closed form where it applies (its peaks' rivals refine the samples of
    the gradient-based methods; only `rows` are searched), else `solver.simulate`."""
    try:
        segs = closed_form.segments(scn) if closed_form.applies(scn) else None
    except DefectiveError:
        segs = None
    if segs is None:
        v, t = channels.peaks(simulate(scn), scn)
        return v, t, [[] for _ in v]
    n = segs[0].outputs.channels
    wanted = list(range(n)) if rows is None else sorted(set(rows))
    few = [
        Segment(g.start, g.length, ExpSum(g.outputs.s, g.outputs.q, g.outputs.a[wanted]))
        for g in segs
    ]
    pv, pt, pr = peaks_and_contenders(few)
    v, t = np.zeros(n), np.zeros(n)
    rivals: list[list[float]] = [[] for _ in range(n)]
    for k, c in enumerate(wanted):
        v[c], t[c], rivals[c] = pv[k], pt[k], pr[k].tolist()
    return v, t, rivals
