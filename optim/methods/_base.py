"""What every method returns, and helpers the methods share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from optim.baselines import den_hartog, host
from optim.evaluate import Design, Evaluator, Verified
from optim.problem import FrontPoint


@dataclass(frozen=True)
class Outcome:
    """Designs a method proposes, how it ended, and (pareto) the front.

    `exhausted` marks a method that caught the budget's end (`Stop`) itself to return what it
    has (pareto: the front of the masses it reached).
    """

    candidates: list[Design]
    converged: bool
    message: str
    front: list[FrontPoint] | None = field(default=None)
    exhausted: bool = False


#: Methods aim this far inside the stroke limit, so that verified designs meet it.
STROKE_MARGIN = 1e-7


def better(a: Verified, b: Verified | None) -> bool:
    """Whether `a` beats `b`: feasible first, then lower objective, else lower violation."""
    if b is None:
        return True
    fa, fb = a.feasible(), b.feasible()
    if fa != fb:
        return fa
    if fa:
        return a.objective < b.objective
    return a.violation() < b.violation()


def best_of(pool: list[Verified]) -> Verified:
    """The design of a non-empty `pool` that beats every other one (`better`)."""
    best = pool[0]
    for v in pool[1:]:
        if better(v, best):
            best = v
    return best


def design(x: np.ndarray) -> Design:
    """A physical design as a tuple of floats."""
    return tuple(float(v) for v in np.asarray(x, float).ravel())


def random_starts(ev: Evaluator, n: int, seed: int) -> list[Design]:
    """`n` seeded designs spread over the log box (Latin hypercube strata)."""
    rng = np.random.default_rng(seed)
    lo, hi = ev.lo[ev.free], ev.hi[ev.free]
    u = (rng.permuted(np.tile(np.arange(n), (ev.dim, 1)), axis=1).T + rng.random((n, ev.dim))) / n
    return [design(d) for d in ev.to_design(lo + u * (hi - lo))]


def den_hartog_start(ev: Evaluator, mass: float | list[float]) -> Design:
    """Den Hartog's tuning of each tuned absorber for its `mass` (kg; one for all, or one
    each), clipped into the box: on its subsystem, or (a beam absorber) on the beam's mode
    that moves most where it sits, as a subsystem of that mode's effective mass and frequency."""
    p = ev.problem
    scn = p.scenarios[0]
    masses = mass if isinstance(mass, list) else [mass] * len(p.tuned)
    parts: list[float] = []
    for ref, m in zip(p.tuned, masses, strict=True):
        ab = den_hartog(host(scn, ref), m)
        parts += [ab.mass, ab.stiffness, ab.damping]
    return design(ev.to_design(ev.to_z(np.array(parts)))[0])


def masses(ev: Evaluator, where: float) -> list[float]:
    """Each tuned absorber's mass at `where` of its log box (0 lowest, 1 highest), kg."""
    lo, hi = ev.lo[0::3], ev.hi[0::3]
    return [float(np.exp(a + where * (b - a))) for a, b in zip(lo, hi, strict=True)]


#: Designs of the seeded Latin-hypercube screen that picks the methods' starts, where each
#: design is simulated (a general problem), and where the batch evaluates them together (a v1
#: problem: about 0.1 s a scenario); at most a quarter of what is left of an evaluation budget.
#: A landscape of narrow notches needs the dense one: on a two-span runway the optimum sits in
#: one of a hundred stiffness notches about 1 % wide, which 128 designs do not find.
SCREEN = 128
SCREEN_BATCHED = 2048


def screened_starts(ev: Evaluator, seed: int, n: int) -> list[Design]:
    """The `n` best designs of a seeded Latin-hypercube screen of the free variables (its
    strata resolve each variable to 1 / size of its log range), feasible ones first."""
    if ev.dim == 0:
        return []
    left = ev.left()
    most = SCREEN if ev.problem.general else SCREEN_BATCHED
    size = most if left is None else max(n, min(most, left // 4))
    pool = random_starts(ev, size, seed)
    obj, stroke = ev.screen(np.array(pool))
    order = np.lexsort((obj, ~ev.feasible_mask(stroke)))
    return [pool[i] for i in order[:n]]
