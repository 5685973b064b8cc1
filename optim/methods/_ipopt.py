"""``ipopt``: epigraph minimax on the casadi twin, exact derivatives, several starts.

``min t  s.t.  -t <= x(t_k; z) <= t`` on the twin's samples (one `t` per scenario for the
``mean`` aggregate), with ``z`` the log of the free absorber parameters, on the samples of
an `Exchange`. After each solve the design is verified at full accuracy; where the true peak
exceeds the epigraph (a peak between samples, or one that grew where no sample was), the new
design's samples join the set and the solve repeats from the best design so far, so the
reported peak is the true one. The result is never worse than the start.

The NLP is built once per layout of the exchange's slots: the samples are its parameters, so
a round costs a solve, not a new symbolic problem.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import casadi as ca
import numpy as np

from optim.evaluate import Evaluator, Verified
from optim.methods._base import STROKE_MARGIN, Design, Outcome, better, design
from optim.methods._exchange import Exchange, Placed
from optim.methods._sampled import run_sampled_ipopt
from optim.twin import Twin

#: Sample re-refinement rounds per start at most.
ROUNDS = 12
#: Trust region of a round around its start (the best design), log units: smallest, largest
#: (the first). After a round whose design was no better (the samples misled the solve) it
#: shrinks to half that step; after one whose design improved with its epigraph within
#: `FAITHFUL` of the truth, it doubles.
RADIUS_MIN, RADIUS_MAX = 1e-3, 16.0
FAITHFUL = 1e-2
#: Relative agreement of the epigraph with the verified peak that ends the rounds; on a twin
#: whose base motion is fitted (moving mass) the twin's own error, `Twin.agreement`, if larger.
AGREEMENT = 1e-6
#: IPOPT iterations per solve at most.
MAX_ITER = 150
#: A solve also ends after this many consecutive iterations at IPOPT's acceptable level
#: (tolerance 1e-6; its default waits 15): a round's samples are provisional, and the
#: verified peak, not IPOPT's last digits, decides whether the rounds end.
ACCEPTABLE_ITER = 3


def run_ipopt(ev: Evaluator, starts: list[Design]) -> Outcome:
    """IPOPT from each start; every verified iterate is a candidate (a general problem's on
    the sampled closed form, `optim.methods._sampled`)."""
    if ev.problem.general:
        return run_sampled_ipopt(ev, starts)
    twin = Twin(ev.problem)
    candidates: list[Design] = []
    messages = []
    converged = False
    exchange = Exchange(ev, twin)  # shared by the starts
    for start in starts:
        best, ok, msg = solve_from(ev, twin, start, exchange)
        candidates.append(best.design)
        converged |= ok
        messages.append(msg)
    return Outcome(candidates, converged, "; ".join(dict.fromkeys(messages)))


def solve_from(
    ev: Evaluator, twin: Twin, start: Design, exchange: Exchange | None = None
) -> tuple[Verified, bool, str]:
    """Rounds of IPOPT from `start`; the best verified design, convergence, IPOPT's word.

    `exchange` holds the sample times and the NLP; each round adds the verified iterate's
    samples. Passing the same one to several starts lets a later start sample from its first
    round what the earlier ones found, on the same NLP.
    """
    z = z_current = ev.to_z(np.array(start))[0]
    best = ev.verify(start)
    current = best
    if exchange is None:
        exchange = Exchange(ev, twin)
    status = "no solve"
    radius = RADIUS_MAX
    lo, hi = ev.lo[ev.free], ev.hi[ev.free]
    for _ in range(ROUNDS):
        exchange.add(z_current, current)
        placed = exchange.place()
        key = ("ipopt", tuple(ev.free), tuple(ev.lo[~ev.free]))  # the NLP fixes the others
        epi = exchange.derived(key, lambda pl: _Epigraph(ev, pl), placed)
        box = (np.maximum(lo, z - radius), np.minimum(hi, z + radius))
        z_new, epigraph, status = epi.solve(z, best, placed, box)
        v = ev.verify(design(ev.to_design(z_new)[0]))
        if epi.budget.spent:
            ev.out_of_budget()  # the budget, not IPOPT, ended the solve
        gap = abs(v.objective - epigraph) / max(v.objective, 1e-300)
        close = gap <= max(AGREEMENT, twin.agreement)
        if _succeeded(status) and not v.feasible():
            close = False  # the stroke peaked where no sample was
        # a design on the trust region's edge (not the box's) may improve further out
        edge = ((z_new <= box[0] + 1e-9) & (box[0] > lo)) | (
            (z_new >= box[1] - 1e-9) & (box[1] < hi)
        )
        z_current, current = z_new, v  # its samples join the set; the next solve starts
        # from the best design
        if better(v, best):
            best, z = v, z_new
            if gap <= FAITHFUL:
                radius = min(2.0 * radius, RADIUS_MAX)
        else:
            step = float(np.abs(z_new - z).max())
            radius = max(min(radius, step) / 2.0, RADIUS_MIN)
            close = close and radius <= RADIUS_MIN  # a worse design: try closer to the best
        if edge.any():
            close = False
        if close:
            return best, _succeeded(status), status
        if not _succeeded(status):
            return best, False, status  # more samples will not mend a solve that failed
    return best, False, f"{status}; samples still refining after {ROUNDS} rounds"


def _succeeded(status: str) -> bool:
    return status.startswith("Solve_Succeeded") or "Acceptable" in status


class _Budget(ca.Callback):
    """IPOPT's iteration callback: asks IPOPT to stop when a solve's share of the evaluation
    budget or the wall time left is spent (`spent` then says so; IPOPT's own `MAX_ITER` is
    not the budget)."""

    def __init__(self, nx: int, ng: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": n_p, "f": 1}
        self.iterations, self.deadline, self.spent = 0, math.inf, False
        self.cap: int | None = None
        self.construct("budget", {})

    def arm(self, cap: int | None, seconds: float) -> None:
        """Limits of the next solve from the budget: iterations (None: none) and wall time, s."""
        self.iterations, self.cap, self.spent = 0, cap, False
        self.deadline = time.perf_counter() + seconds

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.sizes.get(str(ca.nlpsol_out(i)), 0), 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[int]:
        self.iterations += 1  # IPOPT calls at every iteration, its first included
        if self.cap is not None and self.iterations > self.cap:
            self.spent = True
        if time.perf_counter() >= self.deadline:
            self.spent = True
        return [int(self.spent)]


class _Epigraph:
    """``min t s.t. -t <= x_k(z) <= t`` over the slots of `placed` (and the stroke limit).

    Built once on the parametric twin of the exchange's layout; each solve takes the
    parameters that place its samples, and the objective's scale.
    """

    def __init__(self, ev: Evaluator, placed: Placed) -> None:
        p = ev.problem
        self.ev = ev
        fun, owner = placed.fun, placed.owner
        n_scen = len(p.scenarios)
        zf = ca.MX.sym("z", ev.dim)
        params = ca.MX.sym("p", fun.size1_in(1))
        scale = ca.MX.sym("scale")
        parts, k = [], 0
        for i in range(3):
            if ev.free[i]:
                parts.append(zf[k])
                k += 1
            else:
                parts.append(ca.MX(float(ev.lo[i])))
        outs = fun.call([ca.vertcat(*parts), params])
        x = outs[0] / scale
        self.n_t = 1 if p.aggregate == "max" else n_scen
        tees = ca.MX.sym("t", self.n_t)
        select = np.zeros((owner.size, self.n_t))
        select[np.arange(owner.size), 0 if self.n_t == 1 else owner] = 1.0
        tt = ca.mtimes(ca.DM(select), tees)
        g = [x - tt, -x - tt]
        limit = p.max_absorber_stroke
        if limit is not None:
            st = outs[1] / (limit * (1 - STROKE_MARGIN))
            g += [st - 1.0, -st - 1.0]
        self.rows = len(g)  # constraint rows per slot
        f = tees[0] if self.n_t == 1 else ca.sum1(tees) / n_scen
        w, gg, pp = ca.vertcat(zf, tees), ca.vertcat(*g), ca.vertcat(params, scale)
        self.budget = _Budget(w.numel(), gg.numel(), pp.numel())
        self.solver = ca.nlpsol(
            "epigraph",
            "ipopt",
            {"x": w, "f": f, "g": gg, "p": pp},
            {
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-8,
                "ipopt.constr_viol_tol": 1e-10,
                "ipopt.max_iter": MAX_ITER,
                "ipopt.mu_strategy": "adaptive",
                "iteration_callback": self.budget,
                "ipopt.acceptable_iter": ACCEPTABLE_ITER,
            },
        )

    def solve(
        self, z0: np.ndarray, at: Verified, placed: Placed, box: tuple[np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, float, str]:
        """One solve from `z0` (the design `at`) within `box` (bounds of the free log
        variables) on the samples of `placed` (its empty slots stay unconstrained); the new
        z, the aggregated epigraph value, IPOPT's status."""
        ev = self.ev
        scale = max(at.objective, 1e-300)
        peaks = [s.objective / scale * 1.01 for s in at.scenarios]
        t0 = [max(peaks)] if self.n_t == 1 else peaks
        lbx = np.concatenate([box[0], np.zeros(self.n_t)])
        ubx = np.concatenate([box[1], np.full(self.n_t, np.inf)])
        left = ev.left()  # iterations take one constraint evaluation, and line searches more
        cap = None if left is None or (left - 1) // 2 >= MAX_ITER else max(1, (left - 1) // 2)
        self.budget.arm(cap, max(1e-3, ev.seconds_left()))
        sol = self.solver(
            x0=np.concatenate([z0, t0]),
            p=np.concatenate([placed.params, [scale]]),
            lbx=lbx,
            ubx=ubx,
            lbg=-np.inf,
            ubg=np.where(np.tile(placed.used, self.rows), 0.0, np.inf),
        )
        stats = self.solver.stats()
        ev.count(int(stats.get("n_call_nlp_g", 0)) or 1)
        w = np.array(sol["x"]).ravel()
        return w[: ev.dim], float(sol["f"]) * scale, str(stats.get("return_status", "?"))
