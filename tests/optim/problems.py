"""Design problems for the optimiser tests, and their dense-grid optima."""

from __future__ import annotations

import functools
import json

from optim import DesignProblem, reference
from tests.conftest import ROOT


def crane_cab(**update: object) -> DesignProblem:
    """`examples/crane_cab.json` with `update` applied at the top level."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body.update(update)
    return DesignProblem.model_validate(body)


def fixed_mass(objective: str = "displacement", mass: float = 30.0) -> DesignProblem:
    """The crane cab with its absorber mass fixed."""
    p = crane_cab(objective=objective)
    return p.model_copy(update={"bounds": p.bounds_of(0).model_copy(update={"mass": (mass, mass)})})


@functools.cache
def grid_optimum(objective: str = "displacement", mass: float = 30.0) -> float:
    """Dense-grid optimum of `fixed_mass` (100 x 100 grid, five best points polished)."""
    return reference.grid_optimum(fixed_mass(objective, mass))
