"""Robust designs: the worst case over the scenarios' ranges and the problem's tolerances.

The objective is the largest peak over a continuum (every speed, payload and mount position
of the ranges, every subsystem within its tolerances). The optimisers work on a growing set
of worst points, each a fixed scenario, with the aggregate max (the epigraph of ``ipopt`` and
``slp`` takes them as it takes scenarios):

1. start from each continuum's middle (the ranges' middles, the nominal subsystem and
   absorber);
2. optimise over the set; for the design found, find each continuum's worst point (the
   tolerance box's corners, and in each the ranges searched by `solver.envelope.maximise`,
   nested for two);
3. when a continuum's worst exceeds the set's objective by more than `ROBUST_RTOL` of it,
   add that point (and the stroke's worst point when `max_absorber_stroke` is exceeded
   there) and go to 2.

A point at an absorber's tolerance corner is its scenario with factors on the design
(`DesignProblem.factors`): the built absorber. The tolerance box's worst is taken at its
corners (a peak's response to a detuned subsystem or absorber rises away from the tuning on
both sides); the ranges are searched as `simulate`'s envelope searches one.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass

import numpy as np

from optim.evaluate import with_absorber
from optim.problem import DesignProblem, ScenarioValue, WorstCase, built
from solver import channels, closed_form
from solver.closed_form import Segment
from solver.envelope import GRID_MIN, grid_points, maximise, peak_items
from solver.expsum import DefectiveError
from solver.front import simulate
from solver.models import Scenario
from solver.peaks import peaks

#: A continuum's worst may exceed the active set's objective by this share of it.
ROBUST_RTOL = 1e-4
#: Most optimisations (growths of the active set).
MAX_ROUNDS = 8

Design = tuple[float, ...]


NOMINAL = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Point:
    """One worst point: scenario i at the inputs and factors `where`, as a fixed scenario
    and the factors on the design's (mass, stiffness, damping) there."""

    scenario: int
    where: dict[str, float]
    scn: Scenario
    factors: tuple[float, float, float] = NOMINAL


@dataclass(frozen=True)
class Corner:
    """A corner of the tolerance box: its factors by tolerance name, the scenario with the
    subsystem's applied, the factors on the design."""

    where: dict[str, float]
    scn: Scenario
    factors: tuple[float, float, float]

    def built(self, design: Design | None) -> Design | None:
        """The absorber built at this corner for `design`."""
        return built(design, self.factors)


def corners(problem: DesignProblem, i: int) -> list[Corner]:
    """Scenario i at every corner of the tolerance box (of its tuned subsystem and of the
    absorber; just itself without tolerances)."""
    scn, j = problem.scenarios[i], problem.subsystem
    tol = problem.tolerances
    names = {} if tol is None else {f"subsystem_{k}": r for k, r in tol.subsystem.items()}
    names |= {} if tol is None else tol.absorber
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(names)):
        where = {k: 1.0 + s * r for (k, r), s in zip(names.items(), signs, strict=True)}
        factors = (where.get("mass", 1.0), where.get("stiffness", 1.0), where.get("damping", 1.0))
        out.append(Corner(where, _tolerated(scn, j, where), factors))
    return out


def _tolerated(scn: Scenario, j: int, where: dict[str, float]) -> Scenario:
    """`scn` with subsystem j's fields scaled by the ``subsystem_<field>`` factors of
    `where` (its other entries left out)."""
    sub = scn.subsystems[j]
    update = {
        k.removeprefix("subsystem_"): getattr(sub, k.removeprefix("subsystem_")) * f
        for k, f in where.items()
        if k.startswith("subsystem_")
    }
    subs = list(scn.subsystems)
    subs[j] = sub.model_copy(update=update)
    return scn.model_copy(update={"subsystems": subs})


def at_worst(problem: DesignProblem, case: WorstCase | None) -> Scenario:
    """The fixed scenario of `case`'s worst point (its ranged inputs and the subsystem's
    tolerance factors); scenario 0 without a worst case."""
    if case is None:
        return problem.scenarios[0]
    scn = problem.scenarios[case.scenario]
    ranged = {k: v for k, v in case.where.items() if "[" in k}
    return _tolerated(scn.at(ranged) if ranged else scn, problem.subsystem, case.where)


def middle(problem: DesignProblem, i: int) -> Point:
    """Scenario i at its ranges' middles, the subsystem nominal."""
    scn = problem.scenarios[i]
    where = {n: (r.min + r.max) / 2 for n, r in scn.ranges}
    return Point(i, where, scn.at(where))


def _channels(problem: DesignProblem) -> list[str]:
    j = problem.subsystem
    return [f"subsystems[{j}].{problem.quantity}", f"subsystems[{j}].absorber_stroke"]


def _peaks(scn: Scenario, names: list[str]) -> np.ndarray:
    """The peaks `names` (``subsystems[j].<quantity>``) of fixed `scn`: where the closed
    form applies its pieces cut to those channels (the peak search then takes only them),
    else `simulate`'s."""
    parts = [re.fullmatch(r"subsystems\[(\d+)\]\.(\w+)", n) for n in names]
    rows = [channels.channel(int(m[1]), m[2]) for m in parts if m is not None]
    assert len(rows) == len(names), names
    if closed_form.applies(scn):
        try:
            pieces = closed_form.segments(scn)
        except DefectiveError:
            pass
        else:
            cut = [
                Segment(p.start, p.length, p.outputs.project(np.eye(p.outputs.channels)[rows]))
                for p in pieces
            ]
            return peaks(cut)[0]
    found = dict(peak_items(simulate(scn)))
    return np.array([found[n].value if n in found else 0.0 for n in names])


def _over_ranges(scn: Scenario, names: list[str]) -> tuple[np.ndarray, list[dict[str, float]]]:
    """The largest of each peak `names` over `scn`'s ranges, and where each is."""
    ranges = scn.ranges
    if not ranges:
        return _peaks(scn, names), [{}] * len(names)
    name, rng = ranges[-1]

    def fn(x: float) -> tuple[np.ndarray, list[dict[str, float]]]:
        return _over_ranges(scn.at({name: x}), names)

    points = grid_points(scn, name) if len(ranges) == 1 else GRID_MIN
    search = maximise(fn, rng.min, rng.max, inverse=name.endswith(".speed"), points=points)
    values, wheres = [], []
    for c in range(len(names)):
        x, value, inner = search.best(c)
        values.append(value)
        wheres.append({**inner[c], name: x})
    return np.array(values), wheres


def worst(problem: DesignProblem, i: int, design: Design | None) -> tuple[list[Point], np.ndarray]:
    """For `design`, scenario i's worst points of the objective and of the stroke, and the
    two values there."""
    names = _channels(problem)
    best: list[tuple[float, Point]] = [(-np.inf, middle(problem, i))] * len(names)
    for corner in corners(problem, i):
        scn = with_absorber(corner.scn, problem.subsystem, corner.built(design))
        values, wheres = _over_ranges(scn, names)
        for c, (v, w) in enumerate(zip(values, wheres, strict=True)):
            if v > best[c][0]:
                point = Point(i, {**w, **corner.where}, corner.scn.at(w), corner.factors)
                best[c] = (float(v), point)
    return [p for _, p in best], np.array([v for v, _ in best])


@dataclass
class Continuum:
    """The robust loop's state: the active set, and the last design's worst points."""

    problem: DesignProblem
    points: list[Point]
    rounds: int = 0

    @classmethod
    def start(cls, problem: DesignProblem) -> Continuum:
        fixed = [
            Point(i, {}, s) for i, s in enumerate(problem.scenarios) if not _continuous(problem, s)
        ]
        mids = [
            middle(problem, i) for i, s in enumerate(problem.scenarios) if _continuous(problem, s)
        ]
        return cls(problem, fixed + mids)

    def active(self) -> DesignProblem:
        """The problem over the active set (fixed scenarios; not validated again: each lies
        within its scenario's ranges)."""
        fixed = self.problem.model_copy(
            update={"scenarios": [p.scn for p in self.points], "tolerances": None}
        )
        return fixed.with_factors([p.factors for p in self.points])

    def value(self, design: Design | None) -> float:
        """The worst objective of `design` (None: no absorber) over every scenario's
        continuum."""
        j, names = self.problem.subsystem, _channels(self.problem)[:1]
        out = 0.0
        for i, scn in enumerate(self.problem.scenarios):
            for corner in (
                corners(self.problem, i)
                if _continuous(self.problem, scn)
                else [Corner({}, scn, NOMINAL)]
            ):
                built = with_absorber(corner.scn, j, corner.built(design))
                out = max(out, float(_over_ranges(built, names)[0][0]))
        return out

    def check(
        self, design: Design, objective: float
    ) -> tuple[list[ScenarioValue], WorstCase, bool]:
        """Each scenario's worst for `design`; add the worst points that beat the active
        set's `objective` (or its stroke limit). Whether none did."""
        values, top = [], None
        limit = self.problem.max_absorber_stroke
        grown = False
        for i, scn in enumerate(self.problem.scenarios):
            if not _continuous(self.problem, scn):
                p = Point(i, {}, scn)
                v = _over_ranges(
                    with_absorber(scn, self.problem.subsystem, design), _channels(self.problem)
                )[0]
                pts = [p, p]
            else:
                pts, v = worst(self.problem, i, design)
                if v[0] > objective * (1 + ROBUST_RTOL):
                    self.points.append(pts[0])
                    grown = True
                if limit is not None and v[1] > limit * (1 + ROBUST_RTOL):
                    self.points.append(pts[1])
                    grown = True
            values.append(ScenarioValue(objective=float(v[0]), absorber_stroke=float(v[1])))
            if top is None or v[0] > top[0]:
                top = (float(v[0]), pts[0])
        assert top is not None
        case = WorstCase(
            scenario=top[1].scenario,
            where=top[1].where,
            objective=top[0],
            points=len(self.points),
            rounds=self.rounds,
            converged=not grown,
        )
        return values, case, not grown


def _continuous(problem: DesignProblem, scn: Scenario) -> bool:
    tol = problem.tolerances
    return bool(scn.ranges) or (tol is not None and bool(tol.subsystem or tol.absorber))
