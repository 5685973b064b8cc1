"""Design problems for the optimiser tests, and their dense-grid optima."""

from __future__ import annotations

import functools
import json

import numpy as np
from scipy.optimize import minimize

from optim import DesignProblem
from optim.evaluate import evaluate
from solver.batch import batch_peaks
from tests.conftest import ROOT


def crane_cab(**update: object) -> DesignProblem:
    """`examples/crane_cab.json` with `update` applied at the top level."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body.update(update)
    return DesignProblem.model_validate(body)


def fixed_mass(objective: str = "displacement", mass: float = 30.0) -> DesignProblem:
    """The crane cab with its absorber mass fixed."""
    p = crane_cab(objective=objective)
    return p.model_copy(update={"bounds": p.bounds.model_copy(update={"mass": (mass, mass)})})


@functools.cache
def grid_optimum(objective: str = "displacement", mass: float = 30.0) -> float:
    """Best of a 100 x 100 log grid over stiffness and damping, its five best points polished
    by Nelder-Mead on the full-accuracy objective (mass fixed)."""
    p = fixed_mass(objective, mass)
    (k_lo, k_hi), (c_lo, c_hi) = p.bounds.stiffness, p.bounds.damping
    K = np.geomspace(k_lo, k_hi, 100)
    C = np.geomspace(max(c_lo, 1e-6 * c_hi), c_hi, 100)
    KK, CC = np.meshgrid(K, C, indexing="ij")
    d = np.column_stack([np.full(KK.size, mass), KK.ravel(), CC.ravel()])
    v = batch_peaks(p.scenarios[0], d, p.subsystem, quantities=[objective])[objective]

    def f(z: np.ndarray) -> float:
        return evaluate(p, (mass, float(np.exp(z[0])), float(np.exp(z[1])))).objective

    best = np.inf
    for i in np.argsort(v)[:5]:
        r = minimize(f, np.log(d[i, 1:]), method="Nelder-Mead", options={"xatol": 1e-8})
        best = min(best, float(r.fun))
    return best
