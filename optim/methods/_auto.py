"""``auto``: a short global search, then IPOPT from the best points; the best verified wins."""

from __future__ import annotations

from optim.evaluate import Evaluator
from optim.methods._base import Design, Outcome, den_hartog_start, masses
from optim.methods._ipopt import run_ipopt
from optim.methods._optuna import run_optuna

#: Trials of the global search.
GLOBAL_TRIALS = 128
#: IPOPT starts: the global search's best, Den Hartog's heaviest tuning, then its next.
POLISH = 2


def run_auto(ev: Evaluator, starts: list[Design]) -> Outcome:
    """TPE (the starts enqueued first), then IPOPT from its best design and from Den Hartog's
    tuning with the heaviest absorber (or the next distinct design)."""
    trials = GLOBAL_TRIALS
    if ev.problem.max_evaluations is not None:
        trials = max(16, min(trials, ev.problem.max_evaluations // 2))
    found = run_optuna(ev, starts, trials=trials)
    # the global search's best, then Den Hartog's tuning with the heaviest absorber allowed
    # (the engineer's classic, and another basin than the search's runner-up, which mostly
    # shares the best's), then the search's others
    heavy = den_hartog_start(ev, masses(ev, 1.0))
    polish = run_ipopt(ev, _distinct([*found.candidates[:1], heavy, *found.candidates[1:]], POLISH))
    return Outcome(
        found.candidates + polish.candidates,
        polish.converged,
        f"{found.message}; IPOPT: {polish.message}",
    )


def _distinct(designs: list[Design], n: int) -> list[Design]:
    out: list[Design] = []
    for d in designs:
        if all(max(abs(a / b - 1) for a, b in zip(d, o, strict=True)) > 1e-3 for o in out):
            out.append(d)
        if len(out) == n:
            break
    return out
