"""``pareto``: the front of absorber mass against objective.

For a ladder of masses across the mass bounds, stiffness and damping are tuned by IPOPT
(started from Den Hartog's tuning for that mass, from the previous mass's best design and from
the `SCREENED` best designs of a seeded screen at that mass); the non-dominated designs form
the front.
"""

from __future__ import annotations

import numpy as np

from optim.evaluate import Evaluator, ShareSpent, Stop, Verified, absorber
from optim.methods._base import Design, Outcome, best_of, den_hartog_start, screened_starts
from optim.methods._exchange import Exchange
from optim.methods._ipopt import solve_from
from optim.methods._sampled import run_sampled_pareto
from optim.problem import FrontPoint
from optim.twin import Twin

#: Masses on the ladder.
MASSES = 6
#: Best designs of the screen at each mass that start IPOPT too.
SCREENED = 2


def run_pareto(ev: Evaluator, starts: list[Design]) -> Outcome:
    """IPOPT per mass with the mass fixed, from Den Hartog's tuning, from the previous mass's
    best design (continuation along the front) and from the best of a screen at that mass
    (two: from one start, which basin IPOPT ends in can turn on rounding-level differences);
    the front is what no other dominates. A general problem's front is over the tuned
    absorbers' total mass (`optim.methods._sampled`)."""
    p = ev.problem
    if p.general:
        return run_sampled_pareto(ev, starts)
    lo, hi = p.bounds_of(0).mass
    masses = np.geomspace(lo, hi, MASSES) if hi > lo else np.array([lo])
    points: list[Verified] = []
    twin = Twin(p)
    stopped: Stop | None = None
    cut = False  # some mass ended with its share spent, not converged
    previous: Verified | None = None
    for k, m in enumerate(masses):
        try:
            # each mass its share of what is left, so that a budget reaches every mass
            with ev.share(1.0 / (len(masses) - k)), ev.fixing(0, float(m)):
                starts = [den_hartog_start(ev, float(m))]  # the mass is fixed at m
                if previous is not None:
                    starts.append((float(m), previous.design[1], previous.design[2]))
                # and the screen's best at this mass: other basins than the two above
                starts += screened_starts(ev, p.seed + k, SCREENED)
                exchange = Exchange(ev, twin)
                for s in starts:
                    solve_from(ev, twin, s, exchange)
        except ShareSpent:  # this mass's share is spent: its best verified design stands
            cut = True
        except Stop as stop:  # the budget itself ran out: the front of the masses reached
            stopped = stop
        at_m = [v for v in ev.verified if v.design[0] == float(m)]
        if at_m:
            previous = best_of(at_m)
            points.append(previous)
        if stopped is not None:
            break
    if not points:
        raise stopped or Stop("budget exhausted")
    feasible = [v for v in points if v.feasible()] or points
    front: list[FrontPoint] = []
    best_so_far = np.inf
    for v in sorted(feasible, key=lambda v: v.design[0]):
        if v.objective < best_so_far:  # heavier only belongs if it is better
            best_so_far = v.objective
            front.append(
                FrontPoint(
                    absorber=absorber(v.design),
                    objective=v.objective,
                )
            )
    top = best_of(points)
    message = f"front of {len(front)} designs over {len(points)} of {len(masses)} masses"
    if stopped is not None:
        message += f" ({stopped})"
    converged = stopped is None and not cut
    return Outcome([top.design], converged, message, front, exhausted=stopped is not None)
