"""``optuna``: seeded TPE over the log box, evaluated in batches, stroke as a trial constraint.

With `Evaluator.study` set, the search is one share of a study in shared storage: every share
asks and tells on the same study (so each one's sampler learns from all the trials), runs its
part of the budget, and proposes the best trials of the whole study.
"""

from __future__ import annotations

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution

from optim.evaluate import Evaluator, SharedStudy
from optim.methods._base import Design, Outcome, design

#: Trials asked and evaluated together.
BATCH = 64
#: Trials when the problem sets no evaluation budget.
DEFAULT_TRIALS = 640
#: Best screened designs handed on for full-accuracy verification.
VERIFY = 4

#: The first tuned absorber's parameters (v1's names), then ``absorbers[1].log_mass`` ...
NAMES = ("log_mass", "log_stiffness", "log_damping")


def name(i: int) -> str:
    """The trial parameter of design variable i."""
    return NAMES[i % 3] if i < 3 else f"absorbers[{i // 3}].{NAMES[i % 3]}"


def run_optuna(ev: Evaluator, starts: list[Design], trials: int | None = None) -> Outcome:
    """TPE search; the best screened designs (and the starts, enqueued first) are candidates."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    p = ev.problem
    budget = trials or p.max_evaluations or DEFAULT_TRIALS
    shared = ev.study
    if shared is not None:
        budget = -(-budget // shared.shards)
    if p.max_evaluations is not None:  # end in time to verify the best, not by running out
        budget = max(0, min(budget, p.max_evaluations - ev.evaluations - VERIFY))
    study = _study(p.seed, shared)
    free = [i for i in range(ev.free.size) if ev.free[i]]
    dist: dict[str, BaseDistribution] = {
        name(i): FloatDistribution(float(ev.lo[i]), float(ev.hi[i])) for i in free
    }
    if shared is None or shared.shard == 0:
        for s in starts:
            z = ev.to_z(np.array(s))[0]
            study.enqueue_trial({name(i): float(z[k]) for k, i in enumerate(free)})
    screened: list[tuple[float, float, Design]] = []
    limited = any(
        x is not None
        for x in (p.max_absorber_stroke, p.max_station_acceleration, p.max_total_absorber_mass)
    )
    done = 0
    while done < budget:
        n = min(BATCH, budget - done)
        batch = []
        for _ in range(n):
            ev.poll()
            batch.append(study.ask(dist))
        z = np.array([[t.params[name(i)] for i in free] for t in batch])
        designs = ev.to_design(z.reshape(n, len(free)))
        obj, excess = ev.screen(designs)
        for t, o, s, d in zip(batch, obj, excess, designs, strict=True):
            if limited:
                t.set_constraint("limits", float(s))
            violation = max(0.0, float(s))
            t.set_user_attr("violation", violation)
            if shared is not None:
                t.set_user_attr("shard", shared.shard)
            study.tell(t, float(o))
            screened.append((violation, float(o), design(d)))
        done += n
    message = f"TPE over {done} trials (seed {p.seed})"
    if shared is not None:
        screened += _others(study, ev, free)
        message = (
            f"TPE share {shared.shard + 1} of {shared.shards} over {done} trials of study "
            f"{shared.name!r} ({len(study.trials)} trials in all, seed {p.seed + shared.shard})"
        )
    screened.sort()
    return Outcome([d for _, _, d in screened[:VERIFY]], True, message)


def _study(seed: int, shared: SharedStudy | None) -> optuna.Study:
    """A new in-memory study, or this share's view of the shared one."""
    if shared is None:
        sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=BATCH)
        return optuna.create_study(sampler=sampler, direction="minimize")
    sampler = optuna.samplers.TPESampler(
        seed=seed + shared.shard, multivariate=True, n_startup_trials=BATCH, constant_liar=True
    )
    return optuna.create_study(
        storage=shared.storage,
        study_name=shared.name,
        sampler=sampler,
        direction="minimize",
        load_if_exists=True,
    )


def _others(
    study: optuna.Study, ev: Evaluator, free: list[int]
) -> list[tuple[float, float, Design]]:
    """The finished trials of the shared study (every share's), as screened designs."""
    out = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        if t.value is None or any(name(i) not in t.params for i in free):
            continue
        z = np.array([[t.params[name(i)] for i in free]])
        d = ev.to_design(z.reshape(1, len(free)))[0]
        out.append((float(t.user_attrs.get("violation", 0.0)), float(t.value), design(d)))
    return out
