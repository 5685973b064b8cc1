"""Brute-force reference optimum: a dense log grid, its best points polished at full accuracy.

Slow by design; it is the yardstick the optimisers are measured against in tests and benchmarks.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import minimize

from optim.evaluate import Evaluator, evaluate
from optim.problem import DesignProblem


def grid_optimum(problem: DesignProblem, points: int = 100, polish: int = 5) -> float:
    """Best feasible aggregated objective over a grid of `points` per free variable.

    The `polish` best grid points are refined by Nelder-Mead on the full-accuracy objective
    (infeasible designs, by the problem's limits, count as infinitely bad).
    """
    ev = Evaluator(problem.model_copy(update={"time_limit": 1e6, "max_evaluations": None}))
    lo, hi = ev.lo[ev.free], ev.hi[ev.free]
    axes = [np.linspace(a, b, points) for a, b in zip(lo, hi, strict=True)]
    z = np.array(list(itertools.product(*axes)))
    designs = ev.to_design(z)
    obj, excess = ev.screen(designs)
    obj = np.where(ev.feasible_mask(excess), obj, np.inf)

    def f(zz: np.ndarray) -> float:
        d = ev.to_design(zz)[0]
        v = evaluate(problem, tuple(float(x) for x in d))
        return v.objective if v.feasible() else np.inf

    best = float(np.min(obj))
    for i in np.argsort(obj)[:polish]:
        if np.isfinite(obj[i]):
            r = minimize(f, z[i], method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-14})
            best = min(best, float(r.fun))
    return best
