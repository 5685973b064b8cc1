"""``optuna``: seeded TPE over the log box, evaluated in batches, stroke as a trial constraint."""

from __future__ import annotations

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution

from optim.evaluate import Evaluator
from optim.methods._base import Design, Outcome, design

#: Trials asked and evaluated together.
BATCH = 64
#: Trials when the problem sets no evaluation budget.
DEFAULT_TRIALS = 640
#: Best screened designs handed on for full-accuracy verification.
VERIFY = 4

NAMES = ("log_mass", "log_stiffness", "log_damping")


def run_optuna(ev: Evaluator, starts: list[Design], trials: int | None = None) -> Outcome:
    """TPE search; the best screened designs (and the starts, enqueued first) are candidates."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    p = ev.problem
    budget = trials or p.max_evaluations or DEFAULT_TRIALS
    sampler = optuna.samplers.TPESampler(seed=p.seed, multivariate=True, n_startup_trials=BATCH)
    study = optuna.create_study(sampler=sampler, direction="minimize")
    free = [i for i in range(3) if ev.free[i]]
    dist: dict[str, BaseDistribution] = {
        NAMES[i]: FloatDistribution(float(ev.lo[i]), float(ev.hi[i])) for i in free
    }
    for s in starts:
        z = ev.to_z(np.array(s))[0]
        study.enqueue_trial({NAMES[i]: float(z[k]) for k, i in enumerate(free)})
    screened: list[tuple[float, float, Design]] = []
    limit = p.max_absorber_stroke
    done = 0
    while done < budget:
        n = min(BATCH, budget - done)
        batch = [study.ask(dist) for _ in range(n)]
        z = np.array([[t.params[NAMES[i]] for i in free] for t in batch])
        designs = ev.to_design(z.reshape(n, len(free)))
        obj, stroke = ev.screen(designs)
        for t, o, s, d in zip(batch, obj, stroke, designs, strict=True):
            if limit is not None:
                t.set_constraint("absorber_stroke", float(s - limit))
            study.tell(t, float(o))
            violation = 0.0 if limit is None else max(0.0, float(s - limit))
            screened.append((violation, float(o), design(d)))
        done += n
    screened.sort()
    return Outcome(
        [d for _, _, d in screened[:VERIFY]], True, f"TPE over {done} trials (seed {p.seed})"
    )
