"""Optimisation methods, one module each, registered by name in `METHODS`.

A method is a callable ``run(ev: Evaluator, starts: list[design]) -> Outcome``. Its contract:

- evaluate designs only through the `Evaluator` (``screen`` for batches, ``verify`` for full
  accuracy, ``count`` for evaluations made elsewhere), so budgets, progress and history hold;
- let `optim.evaluate.Stop` propagate when the budget runs out: the front door then reports the
  best design verified so far with status ``budget_exhausted``;
- return the designs it proposes in `Outcome.candidates`; the front door verifies each at full
  accuracy and keeps the best feasible one (or the least violating when none is feasible).
"""

from __future__ import annotations

from collections.abc import Callable

from optim.evaluate import Design, Evaluator
from optim.methods._auto import run_auto
from optim.methods._base import Outcome
from optim.methods._ipopt import run_ipopt
from optim.methods._optuna import run_optuna
from optim.methods._pareto import run_pareto
from optim.methods._slp import run_slp

Run = Callable[[Evaluator, list[Design]], Outcome]

METHODS: dict[str, Run] = {
    "auto": run_auto,
    "ipopt": run_ipopt,
    "optuna": run_optuna,
    "slp": run_slp,
    "pareto": run_pareto,
}

__all__ = ["METHODS", "Outcome"]
