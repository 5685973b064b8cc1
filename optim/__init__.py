"""dvatune optimisation: absorber tuning on top of `solver`; no HTTP here.

Names load on first use: importing the problem and result models does not load casadi,
cvxpy or optuna.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from optim.baselines import den_hartog
    from optim.evaluate import SharedStudy
    from optim.front import optimize
    from optim.problem import DesignProblem, DesignResult, Status

_HOMES = {
    "den_hartog": "optim.baselines",
    "SharedStudy": "optim.evaluate",
    "optimize": "optim.front",
    "DesignProblem": "optim.problem",
    "DesignResult": "optim.problem",
    "Status": "optim.problem",
}


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'optim' has no attribute {name!r}")


__all__ = ["DesignProblem", "DesignResult", "SharedStudy", "Status", "den_hartog", "optimize"]
