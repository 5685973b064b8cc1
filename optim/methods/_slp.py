"""``slp``: minimax sequential linear programming with cvxpy and a trust region.

At ``z`` every sampled ``+-x_k`` near the peaks is linearised with the twin's Jacobian ``J_k``
and ``min t  s.t.  +-(x_k + J_k d) <= t, |d|_inf <= rho`` is solved (Clarabel through cvxpy,
HiGHS as fallback). The step is followed further while the sampled peak keeps falling by a fair
share of the predicted fall; ``rho`` grows after good steps and shrinks after poor ones. When
the trust region closes, the design is verified at full accuracy; the samples are an
`Exchange` set, so a true peak between samples (or one that grew where no sample was) adds the
design's samples and the iteration goes on.
"""

from __future__ import annotations

import casadi as ca
import cvxpy as cp
import numpy as np

from optim.evaluate import Evaluator, Verified
from optim.methods._base import STROKE_MARGIN, Design, Outcome, better, design
from optim.methods._exchange import Exchange, Placed
from optim.methods._sampled import run_sampled_slp
from optim.twin import Twin

#: LP iterations in all at most.
MAX_ITER = 80
#: Initial and smallest trust-region radius, in log units.
RHO0, RHO_MIN = 0.3, 1e-8
#: Samples below this fraction of their scenario's peak stay out of the LP.
ACTIVE = 0.3
#: Weight of the relative stroke excess against the (scaled) objective.
PENALTY = 10.0
#: Verification rounds (sample re-refinement) at most.
ROUNDS = 8


def run_slp(ev: Evaluator, starts: list[Design]) -> Outcome:
    """SLP from each start; the best verified design of each is a candidate (a general
    problem's on the sampled closed form, `optim.methods._sampled`)."""
    if ev.problem.general:
        return run_sampled_slp(ev, starts)
    exchange = Exchange(ev, Twin(ev.problem))  # shared by the starts
    results = [_from(ev, exchange, s) for s in starts]
    return Outcome(
        [r.design for r, _, _ in results],
        any(ok for _, ok, _ in results),
        "; ".join(dict.fromkeys(m for _, _, m in results)),
    )


def _from(ev: Evaluator, exchange: Exchange, start: Design) -> tuple[Verified, bool, str]:
    best = current = ev.verify(start)
    z = ev.to_z(np.array(best.design))[0]
    iterations, converged, message = 0, False, "iteration limit"
    for _ in range(ROUNDS):
        exchange.add(z, current)
        placed = exchange.place()
        fun, lin = exchange.derived("slp", _linearisation, placed)
        z, merit, iterations, closed = _iterate(ev, fun, lin, placed, z, iterations)
        v = current = ev.verify(design(ev.to_design(z)[0]))
        if better(v, best):
            best = v
        if closed and abs(v.objective - merit) <= 1e-6 * v.objective:
            converged, message = True, "trust region closed"
            break
        if iterations >= MAX_ITER:
            break
    return best, converged, message


def _linearisation(placed: Placed) -> tuple[ca.Function, ca.Function]:
    """``(z, p) -> [values...]`` and ``(z, p) -> [values..., jacobians...]`` of the objective
    (and stroke) samples of `placed`'s layout."""
    fun = placed.fun
    z = ca.MX.sym("z", 3)
    p = ca.MX.sym("p", fun.size1_in(1))
    outs = fun.call([z, p])
    return fun, ca.Function("linearised", [z, p], [*outs, *[ca.jacobian(o, z) for o in outs]])


def _merit(ev: Evaluator, vals: list[np.ndarray], owner: np.ndarray, scale: float) -> float:
    """Sampled objective plus `PENALTY` times the relative stroke excess (elastic mode)."""
    x = vals[0]
    peaks = [np.abs(x[owner == i]).max() for i in range(len(ev.problem.scenarios))]
    value = float(max(peaks) if ev.problem.aggregate == "max" else np.mean(peaks))
    limit = ev.problem.max_absorber_stroke
    if limit is not None:
        excess = np.abs(vals[1]).max() / (limit * (1 - STROKE_MARGIN)) - 1.0
        value += PENALTY * scale * max(0.0, float(excess))
    return value


def _iterate(
    ev: Evaluator,
    fun: ca.Function,
    lin: ca.Function,
    placed: Placed,
    z: np.ndarray,
    iterations: int,
) -> tuple[np.ndarray, float, int, bool]:
    """Trust-region LP steps on the twin; the final z, its sampled merit, iterations, closed."""
    p = ev.problem
    limit = p.max_absorber_stroke
    n_scen = len(p.scenarios)
    rho = RHO0

    owner, params = placed.owner, placed.params

    def at(z: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        res = [np.array(r) for r in lin.call([ev.full_log(z), params])]
        ev.count(1)
        n = len(res) // 2
        return [r.ravel() for r in res[:n]], [r[:, ev.free] for r in res[n:]]

    def values(z: np.ndarray) -> list[np.ndarray]:  # a trial point: no Jacobian needed yet
        ev.count(1)
        return [np.array(r).ravel() for r in fun.call([ev.full_log(z), params])]

    vals, jacs = at(z)
    scale = max(float(np.abs(vals[0]).max()), 1e-300)
    merit = _merit(ev, vals, owner, scale)
    while iterations < MAX_ITER:
        iterations += 1
        x, J = vals[0] / scale, jacs[0] / scale
        d = cp.Variable(ev.dim)
        n_t = 1 if p.aggregate == "max" else n_scen
        t = cp.Variable(n_t)
        cons = [cp.abs(d) <= rho, z + d >= ev.lo[ev.free], z + d <= ev.hi[ev.free]]
        for i in range(n_scen):
            mine = owner == i
            rows = mine & (np.abs(x) >= ACTIVE * np.abs(x[mine]).max())
            cons.append(cp.abs(x[rows] + J[rows] @ d) <= (t[0] if n_t == 1 else t[i]))
        goal = t[0] if n_t == 1 else cp.sum(t) / n_t
        if limit is not None:  # elastic: a penalised slack keeps the LP feasible
            scale_s = limit * (1 - STROKE_MARGIN)
            s, Js = vals[1] / scale_s, jacs[1] / scale_s
            rows = np.abs(s) >= ACTIVE * np.abs(s).max()
            slack = cp.Variable(nonneg=True)
            cons.append(cp.abs(s[rows] + Js[rows] @ d) <= 1.0 + slack)
            goal = goal + PENALTY * slack
        lp = cp.Problem(cp.Minimize(goal), cons)
        try:
            lp.solve(solver=cp.CLARABEL)
        except cp.SolverError:
            lp.solve(solver=cp.HIGHS)
        if d.value is None:  # the LP failed numerically: shrink the trust region
            rho /= 4
        else:
            predicted = merit - float(lp.value) * scale
            step = np.asarray(d.value)
            accepted = False
            alpha = 1.0
            while alpha <= 64.0:  # a valley bends away from the box: follow the step further
                trial = np.clip(z + alpha * step, ev.lo[ev.free], ev.hi[ev.free])
                v_new = values(trial)
                new = _merit(ev, v_new, owner, scale)
                gain = merit - new
                if not (predicted > 0 and gain >= 0.1 * alpha * predicted):
                    break
                best_step = (trial, new, gain)
                accepted = True
                alpha *= 2.0
            if accepted:
                z, merit, gain = best_step
                vals, jacs = at(z)
                if gain >= 0.75 * predicted:
                    rho = min(2 * rho, 2.0)
            else:
                rho /= 4
            if 0 <= predicted <= 1e-12 * merit:
                return z, merit, iterations, True
        if rho < RHO_MIN:
            return z, merit, iterations, True
    return z, merit, iterations, False
