"""`optimize`: the front door of the optimisers (the package exports it as `optim.optimize`)."""

from __future__ import annotations

import time
from contextlib import AbstractContextManager
from dataclasses import dataclass

from optim import verdict
from optim.baselines import classical
from optim.evaluate import (
    Evaluator,
    Progress,
    SharedStudy,
    Stop,
    Verified,
    absorbers,
    evaluate,
    evaluate_all,
)
from optim.methods import METHODS
from optim.methods._base import Design, best_of, den_hartog_start, masses, screened_starts
from optim.methods._sampled import why_not as sampled_why_not
from optim.problem import (
    DETUNING_FACTORS,
    Baselines,
    DesignProblem,
    DesignResult,
    DetuningPoint,
    FrontPoint,
    Method,
    ModelCheck,
    Status,
)
from optim.robust import MAX_ROUNDS, ROBUST_RTOL, Continuum
from optim.twin import TwinUnavailableError, unsupported
from solver.front import resolve_modes
from solver.integrate import TimeLimitError, deadline
from solver.models import LoadModel

#: Relative difference between the optimised and the full load model's objective beyond which
#: the result's message says the load model matters.
MODEL_GAP = 0.05

#: The whole call (search, then baselines and final verification) ends its time integrations
#: within ``GRACE * time_limit + GRACE_SECONDS``; the search itself keeps ``time_limit``.
GRACE, GRACE_SECONDS = 2.0, 10.0
#: Seconds the detuning table and the full model's check may each run past the problem's
#: `time_limit` (each takes what is left of it, and this); past them the result says which
#: was not made.
CHECK_GRACE = 1.0
#: How many of the best designs of the seeded screen join Den Hartog's tuning as starts.
SCREENED_STARTS = 2


def optimize(
    problem: DesignProblem, *, progress: Progress | None = None, study: SharedStudy | None = None
) -> DesignResult:
    """Tune the absorber of `problem` (or its `tune` set): the best verified design and how
    good it is.

    Parameters
    ----------
    problem : DesignProblem
        The design problem (validated).
    progress : callable, optional
        Called as ``progress(evaluations, best)``; returning True stops the run, which
        then reports the best design found so far.
    study : SharedStudy, optional
        Run the global search (methods ``optuna`` and ``auto``) as one share of a study
        in shared storage; see `SharedStudy`.

    Returns
    -------
    DesignResult. Numerical trouble is reported in `status` and `message`, not raised.

    Raises
    ------
    solver.integrate.TimeLimitError
        (a ValueError) when scenarios that need time integration are so slow that not even
        the baselines fit in ``GRACE`` times the time limit.
    """
    with deadline(GRACE * problem.time_limit + GRACE_SECONDS):
        problem = with_mode_counts(problem)
        if problem.continuous:
            return _robust(problem, progress, study)
        return _optimize(problem, progress, study)


def with_mode_counts(problem: DesignProblem) -> DesignProblem:
    """`problem` with every scenario's modes "auto" resolved to the count its peaks converge
    at, as given (`solver.front.resolve_modes`): the optimisers then take a fixed count."""
    if all(s.modes != "auto" for s in problem.scenarios):
        return problem
    return problem.model_copy(update={"scenarios": [resolve_modes(s) for s in problem.scenarios]})


@dataclass
class Found:
    """What a search ended with: its evaluator, the best verified design, how it ended."""

    ev: Evaluator
    best: Verified
    status: Status
    message: str
    method: Method
    front: list[FrontPoint] | None


def _optimize(
    problem: DesignProblem, progress: Progress | None, study: SharedStudy | None
) -> DesignResult:
    return report(problem, search(problem, progress, study))


def _robust(
    problem: DesignProblem, progress: Progress | None, study: SharedStudy | None
) -> DesignResult:
    """A worst case over ranges and tolerances: searches over a growing set of worst points
    (`optim.robust`), each round within what is left of the time limit; the result's values
    are the continuum's worst."""
    start = time.perf_counter()
    end = start + problem.time_limit
    state = Continuum.start(problem)
    spent = 0  # evaluations of the rounds before: the progress reported keeps counting

    def counted(n: int, best: float) -> bool | None:
        return None if progress is None else progress(spent + n, best)

    while True:
        state.rounds += 1
        left = max(end - time.perf_counter(), 0.1 * problem.time_limit)
        active = state.active().model_copy(update={"time_limit": left})
        # each round's objective differs (its set): a shared study would mix them
        found = search(active, counted if progress is not None else None, None)
        spent += found.ev.evaluations
        values, case, done = state.check(found.best.design, found.best.objective)
        if done or state.rounds >= MAX_ROUNDS or time.perf_counter() >= end:
            break
    res = report(active, found)
    bare = state.value(None)
    baselines = Baselines(
        no_absorber=bare,
        **{n: state.value(d) for n, d in classical(problem, found.best.design).items()},
    )
    stroke = max(v.absorber_stroke for v in values)
    limit = problem.max_absorber_stroke
    feasible = limit is None or stroke <= limit * (1 + ROBUST_RTOL)
    status, message = res.status, res.message
    if study is not None:
        message = _joined(message, "a worst case is searched in rounds by one process alone")
    if not feasible and status is not Status.infeasible:
        status = Status.infeasible
        message = _joined(
            f"the stroke reaches {stroke:.6g} m over the ranges and tolerances, above "
            f"max_absorber_stroke = {limit} m",
            message,
        )
    elif not done:
        status = Status.not_converged if status is Status.converged else status
        message = _joined(
            f"the worst case over the ranges and tolerances is {case.objective:.6g}, above "
            f"the {case.points} worst points' {found.best.objective:.6g} after "
            f"{state.rounds} rounds",
            message,
        )
    return res.model_copy(
        update={
            "objective": case.objective,
            "baselines": baselines,
            "reduction": 1.0 - case.objective / bare if bare > 0 else 0.0,
            "absorber_stroke": stroke,
            "feasible": feasible,
            "scenarios": values,
            "status": status,
            "message": message,
            "worst_case": case,
            "evaluations": spent,
            "wall_time": time.perf_counter() - start,
        }
    )


def search(problem: DesignProblem, progress: Progress | None, study: SharedStudy | None) -> Found:
    """Run `problem`'s method (or the one that can run) from Den Hartog's tuning and the
    screen's best: the best verified design, feasible first."""
    ev = Evaluator(problem, progress=progress, study=study)
    method = problem.method
    if problem.general:
        why_not, needs = sampled_why_not(ev), "the closed form"
    else:
        why_not = next((r for r in (unsupported(s) for s in problem.scenarios) if r), None)
        why_not, needs = (f"a scenario {why_not}" if why_not else None), "the casadi twin"
    if method in ("ipopt", "slp", "auto", "pareto") and why_not:
        method = "optuna"
    status, message, front = Status.converged, "", None
    candidates: list[Design] = []
    starts = [dh_start(ev)]
    try:
        if ev.dim == 0:  # every variable fixed: nothing to search, only to evaluate
            raise _Fixed
        starts += screened_starts(ev, problem.seed, SCREENED_STARTS)
        try:
            outcome = METHODS[method](ev, starts)
        except TwinUnavailableError as exc:  # found only when the twin is built
            why_not, method = f"a scenario {exc}", "optuna"
            outcome = METHODS[method](ev, starts)
        candidates, front, message = outcome.candidates, outcome.front, outcome.message
        if outcome.exhausted:
            status = Status.budget_exhausted
        elif not outcome.converged:
            status = Status.not_converged
        if method != problem.method:
            message = f"{problem.method} needs {needs}, but {why_not}; used optuna. {message}"
    except _Fixed:
        message = "every variable is fixed by its bounds; the design was evaluated"
    except Stop as stop:
        status, message = Status.budget_exhausted, str(stop)
    except (ValueError, RuntimeError, ArithmeticError) as exc:  # numerical trouble: report it
        status, message = Status.failed, f"{type(exc).__name__}: {exc}"
    best = _best(ev, candidates, starts[0])
    return Found(ev, best, status, message, method, front)


def report(problem: DesignProblem, found: Found) -> DesignResult:
    """The result of a search: its design, the baselines, the verdict, the detuning table
    and the full model's check."""
    ev, best, status, message, method = (
        found.ev,
        found.best,
        found.status,
        found.message,
        found.method,
    )
    feasible = best.feasible()
    if not feasible:
        status = Status.infeasible
        message = f"no design met {_limits(problem, best)}. {message}"
    tuned = classical(problem, best.design)
    bare, *tunings = evaluate_all(problem, [None, *tuned.values()])
    baselines = Baselines(
        no_absorber=bare.objective,
        **{name: v.objective for name, v in zip(tuned, tunings, strict=True)},
    )
    if (
        feasible
        and status is not Status.failed
        and not verdict.benefits(best.objective, bare.objective)
    ):
        if problem.general:
            why = (
                f"no tuning of the {len(problem.tuned)} tuned absorbers within their bounds "
                f"lowers the peak {problem.quantity} ({best.objective:.6g} {problem.unit}) "
                f"below the structure's without them ({bare.objective:.6g} {problem.unit})."
            )
        else:
            why = verdict.explain(problem, best.objective, bare.objective, best.design[0])
        if status is Status.budget_exhausted:  # the search did not end: no verdict yet
            message = f"{message}; so far {why}"
        else:
            status, message = Status.no_benefit, f"{why} {message}"
    try:
        with _what_is_left(ev):
            detuned = detuning(problem, best.design)
    except TimeLimitError:
        detuned = []
        message = _joined(message, "no detuning table: the time limit was spent")
    try:
        with _what_is_left(ev):
            check = model_check(problem, best)
    except TimeLimitError:
        check = None
        message = _joined(
            message, "no moving-mass check: the time limit was spent before it could end"
        )
    except ValueError as exc:  # the full model's simulation refused (its bounds): say so
        check = None
        message = _joined(message, f"no moving-mass check: {exc}")
    if check is not None and abs(check.difference) > MODEL_GAP:
        message = _joined(
            message,
            f"under the full moving-mass model this design's objective is "
            f"{check.objective:.6g} ({check.difference:+.1%}) and the bare subsystem's "
            f"{check.no_absorber:.6g}: the load model matters here",
        )
    parts = absorbers(best.design)
    return DesignResult(
        absorber=parts[0],
        absorbers=parts,
        objective=best.objective,
        baselines=baselines,
        reduction=1.0 - best.objective / bare.objective if bare.objective > 0 else 0.0,
        absorber_stroke=best.stroke,
        feasible=feasible,
        scenarios=best.scenarios,
        front=found.front,
        model_check=check,
        method=method,
        status=status,
        message=message.strip() or status.value,
        evaluations=ev.evaluations,
        wall_time=ev.elapsed,
        seed=problem.seed,
        history=ev.history,
        detuning=detuned,
    )


def detuning(problem: DesignProblem, design: Design) -> list[DetuningPoint]:
    """The objective of `design` with the tuned absorbers' stiffnesses, then the subsystem's,
    scaled by each of `DETUNING_FACTORS`."""
    factors = DETUNING_FACTORS

    def scaled(f: float) -> Design:
        return tuple(x * f if i % 3 == 1 else x for i, x in enumerate(design))

    out = [
        DetuningPoint(variable="absorber_stiffness", factor=f, objective=v.objective)
        for f, v in zip(factors, evaluate_all(problem, [scaled(f) for f in factors]), strict=True)
    ]
    for f in factors:
        if any(problem.subsystem >= len(s.subsystems) for s in problem.scenarios):
            break  # a beam-only problem (`tune`, a station objective): no subsystem to detune
        value = evaluate(problem.with_subsystem_stiffness(f), design).objective
        out.append(DetuningPoint(variable="subsystem_stiffness", factor=f, objective=value))
    return out


def model_check(problem: DesignProblem, best: Verified) -> ModelCheck | None:
    """`best` and the bare subsystem re-evaluated with every scenario under ``moving_mass``;
    None when they all use it already."""
    if all(s.load_model == LoadModel.moving_mass for s in problem.scenarios):
        return None
    if not all(s.collocated for s in problem.scenarios):
        raise ValueError(
            "on beams other than one pinned-pinned span, imported modes or beam absorbers "
            "the full model runs by time integration only, too slow to check here"
        )
    # the bare subsystem first: its beam's pass, kept, then serves the design
    without, with_design = evaluate_all(problem.under(LoadModel.moving_mass), [None, best.design])
    objective, bare = with_design.objective, without.objective
    difference = objective / best.objective - 1.0 if best.objective > 0 else 0.0
    return ModelCheck(objective=objective, no_absorber=bare, difference=difference)


def _limits(problem: DesignProblem, best: Verified) -> str:
    """The limits a design missed, and how far the least violating one is off them."""
    said = []
    if problem.max_absorber_stroke is not None:
        said.append(
            f"max_absorber_stroke = {problem.max_absorber_stroke} m (the least violating "
            f"design's stroke is {best.stroke:.6g} m)"
        )
    if problem.max_station_acceleration is not None:
        acc = max(v.station_acceleration or 0.0 for v in best.scenarios)
        said.append(
            f"max_station_acceleration = {problem.max_station_acceleration} m/s^2 (its "
            f"stations reach {acc:.6g} m/s^2)"
        )
    if problem.max_total_absorber_mass is not None:
        said.append(
            f"max_total_absorber_mass = {problem.max_total_absorber_mass} kg (its absorbers "
            f"weigh {best.mass:.6g} kg)"
        )
    return " and ".join(said)


def _what_is_left(ev: Evaluator) -> AbstractContextManager[None]:
    """A `deadline` of what is left of the problem's `time_limit`, and `CHECK_GRACE`."""
    return deadline(max(ev.problem.time_limit - ev.elapsed, 0.0) + CHECK_GRACE)


def _joined(*parts: str) -> str:
    """Message parts joined by semicolons, empty ones left out."""
    return "; ".join(p.strip() for p in parts if p.strip())


class _Fixed(Exception):  # noqa: N818 (control flow, not an error)
    """No free variable."""


def dh_start(ev: Evaluator) -> Design:
    """Den Hartog's tuning for the middle (geometric) mass of each, clipped into the box."""
    return den_hartog_start(ev, masses(ev, 0.5))


def _best(ev: Evaluator, candidates: list[Design], fallback: Design) -> Verified:
    """The best of the candidates and of everything verified, at full accuracy."""
    pool = list(ev.verified)
    for d in candidates:
        try:
            pool.append(ev.verify(d))
        except Stop:
            pool.append(evaluate(ev.problem, d))
    if not pool:
        pool.append(evaluate(ev.problem, fallback))
    return best_of(pool)
