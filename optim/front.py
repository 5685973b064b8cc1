"""`optimize`: the front door of the optimisers (the package exports it as `optim.optimize`)."""

from __future__ import annotations

import numpy as np

from optim import verdict
from optim.baselines import den_hartog
from optim.evaluate import Evaluator, Progress, SharedStudy, Stop, Verified, absorber, evaluate
from optim.methods import METHODS
from optim.methods._base import Design, best_of, den_hartog_start, screened_starts
from optim.problem import Baselines, DesignProblem, DesignResult, Status
from optim.twin import supported
from solver.integrate import deadline

#: The whole call (search, then baselines and final verification) ends its time integrations
#: within ``GRACE * time_limit + GRACE_SECONDS``; the search itself keeps ``time_limit``.
GRACE, GRACE_SECONDS = 2.0, 10.0
#: How many of the best designs of the seeded screen join Den Hartog's tuning as starts.
SCREENED_STARTS = 2


def optimize(
    problem: DesignProblem, *, progress: Progress | None = None, study: SharedStudy | None = None
) -> DesignResult:
    """Tune the absorber of `problem`: the best verified design and how good it is.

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
        return _optimize(problem, progress, study)


def _optimize(
    problem: DesignProblem, progress: Progress | None, study: SharedStudy | None
) -> DesignResult:
    ev = Evaluator(problem, progress=progress, study=study)
    method = problem.method
    if method in ("ipopt", "slp", "auto", "pareto") and not all(
        supported(s) for s in problem.scenarios
    ):
        method = "optuna"  # the twin needs one-way coupling on the closed form
    status, message, front = Status.converged, "", None
    candidates: list[Design] = []
    starts = [dh_start(ev)]
    try:
        if ev.dim == 0:  # every variable fixed: nothing to search, only to evaluate
            raise _Fixed
        starts += screened_starts(ev, problem.seed, SCREENED_STARTS)
        outcome = METHODS[method](ev, starts)
        candidates, front, message = outcome.candidates, outcome.front, outcome.message
        if outcome.exhausted:
            status = Status.budget_exhausted
        elif not outcome.converged:
            status = Status.not_converged
        if method != problem.method:
            message = f"{problem.method} needs the casadi twin; used optuna. {message}"
    except _Fixed:
        message = "every variable is fixed by its bounds; the design was evaluated"
    except Stop as stop:
        status, message = Status.budget_exhausted, str(stop)
    except (ValueError, RuntimeError, ArithmeticError) as exc:  # numerical trouble: report it
        status, message = Status.failed, f"{type(exc).__name__}: {exc}"
    best = _best(ev, candidates, starts[0])
    limit = problem.max_absorber_stroke
    feasible = best.feasible(limit)
    if not feasible:
        status = Status.infeasible
        message = (
            f"no design met max_absorber_stroke = {limit} m; least violating has a stroke of "
            f"{best.stroke:.6g} m. {message}"
        )
    bare = evaluate(problem, None)
    if (
        feasible
        and status is not Status.failed
        and not verdict.benefits(best.objective, bare.objective)
    ):
        why = verdict.explain(problem, best.objective, bare.objective, best.design[0])
        if status is Status.budget_exhausted:  # the search did not end: no verdict yet
            message = f"{message}; so far {why}"
        else:
            status, message = Status.no_benefit, f"{why} {message}"
    dh = den_hartog(problem.scenarios[0].subsystems[problem.subsystem], best.design[0])
    dh_val = evaluate(problem, (dh.mass, dh.stiffness, dh.damping))
    return DesignResult(
        absorber=absorber(best.design),
        objective=best.objective,
        baselines=Baselines(no_absorber=bare.objective, den_hartog=dh_val.objective),
        reduction=1.0 - best.objective / bare.objective if bare.objective > 0 else 0.0,
        absorber_stroke=best.stroke,
        feasible=feasible,
        scenarios=best.scenarios,
        front=front,
        method=problem.method,
        status=status,
        message=message.strip() or status.value,
        evaluations=ev.evaluations,
        wall_time=ev.elapsed,
        seed=problem.seed,
        history=ev.history,
    )


class _Fixed(Exception):  # noqa: N818 (control flow, not an error)
    """No free variable."""


def dh_start(ev: Evaluator) -> Design:
    """Den Hartog's tuning for the middle (geometric) mass, clipped into the box."""
    return den_hartog_start(ev, float(np.exp(0.5 * (ev.lo[0] + ev.hi[0]))))


def _best(ev: Evaluator, candidates: list[Design], fallback: Design) -> Verified:
    """The best of the candidates and of everything verified, at full accuracy."""
    limit = ev.problem.max_absorber_stroke
    pool = list(ev.verified)
    for d in candidates:
        try:
            pool.append(ev.verify(d))
        except Stop:
            pool.append(evaluate(ev.problem, d))
    if not pool:
        pool.append(evaluate(ev.problem, fallback))
    return best_of(pool, limit)
