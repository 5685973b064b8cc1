"""``ipopt``: epigraph minimax on the casadi twin, exact derivatives, several starts.

``min t  s.t.  -t <= x(t_k; z) <= t`` on the twin's samples (one `t` per scenario for the
``mean`` aggregate), with ``z`` the log of the free absorber parameters. After each solve the
design is verified at full accuracy; where the true peak exceeds the epigraph (a peak between
samples), its times join the samples and the solve repeats from there, so the reported peak is
the true one. The result is never worse than the start.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optim.evaluate import Evaluator, Verified
from optim.methods._base import STROKE_MARGIN, Design, Outcome, better, design
from optim.twin import Twin

#: Sample re-refinement rounds per start at most.
ROUNDS = 6
#: Relative agreement of the epigraph with the verified peak that ends the rounds.
AGREEMENT = 1e-6
#: IPOPT iterations per solve at most.
MAX_ITER = 150


def run_ipopt(ev: Evaluator, starts: list[Design]) -> Outcome:
    """IPOPT from each start; every verified iterate is a candidate."""
    twin = Twin(ev.problem)
    candidates: list[Design] = []
    messages = []
    converged = False
    extra: list[list[float]] = [[] for _ in ev.problem.scenarios]  # shared by the starts
    for start in starts:
        best, ok, msg = solve_from(ev, twin, start, extra)
        candidates.append(best.design)
        converged |= ok
        messages.append(msg)
    return Outcome(candidates, converged, "; ".join(dict.fromkeys(messages)))


def solve_from(
    ev: Evaluator, twin: Twin, start: Design, extra: list[list[float]] | None = None
) -> tuple[Verified, bool, str]:
    """Rounds of IPOPT from `start`; the best verified design, convergence, IPOPT's word.

    `extra` holds per scenario the peak times sampled besides the grid; each round adds the
    verified iterate's. Passing the same lists to several starts lets a later start sample
    from its first round the peaks the earlier ones found.
    """
    p = ev.problem
    limit = p.max_absorber_stroke
    z = ev.to_z(np.array(start))[0]
    best = ev.verify(start)
    current = best
    if extra is None:
        extra = [[] for _ in p.scenarios]
    status = "no solve"
    for _ in range(ROUNDS):
        for i, times in enumerate(current.times):
            extra[i] += times
        samples = [twin.grid(i, extra[i]) for i in range(len(p.scenarios))]
        channels = [p.objective] + (["absorber_stroke"] if limit is not None else [])
        fun = twin.function(channels, samples)
        owner = np.concatenate([np.full(s.global_times().size, i) for i, s in enumerate(samples)])
        epi = _Epigraph(ev, fun, owner, current)
        z_new, epigraph, status = epi.solve(z, current)
        v = ev.verify(design(ev.to_design(z_new)[0]))
        if better(v, best, limit):
            best = v
        if epi.capped and status.startswith("Maximum_Iterations"):
            ev.out_of_budget()  # the budget, not IPOPT, ended the solve
        close = abs(v.objective - epigraph) <= AGREEMENT * max(v.objective, 1e-300)
        z, current = z_new, v
        if close:
            return best, _succeeded(status), status
        if not _succeeded(status):
            return best, False, status  # more samples will not mend a solve that failed
    return best, False, f"{status}; samples still refining after {ROUNDS} rounds"


def _succeeded(status: str) -> bool:
    return status.startswith("Solve_Succeeded") or "Acceptable" in status


class _Epigraph:
    """``min t s.t. -t <= x_k(z) <= t`` over every sample of a round (and the stroke limit)."""

    def __init__(self, ev: Evaluator, fun: ca.Function, owner: np.ndarray, at: Verified):
        p = ev.problem
        self.ev, self.owner = ev, owner
        self.scale = max(at.objective, 1e-300)
        n_scen = len(p.scenarios)
        zf = ca.MX.sym("z", ev.dim)
        parts, k = [], 0
        for i in range(3):
            if ev.free[i]:
                parts.append(zf[k])
                k += 1
            else:
                parts.append(ca.MX(float(ev.lo[i])))
        outs = fun.call([ca.vertcat(*parts)])
        x = outs[0] / self.scale
        self.n_t = 1 if p.aggregate == "max" else n_scen
        tees = ca.MX.sym("t", self.n_t)
        select = np.zeros((owner.size, self.n_t))
        select[np.arange(owner.size), 0 if self.n_t == 1 else owner] = 1.0
        tt = ca.mtimes(ca.DM(select), tees)
        g = [x - tt, -x - tt]
        self.limit = p.max_absorber_stroke
        if self.limit is not None:
            st = outs[1] / (self.limit * (1 - STROKE_MARGIN))
            g += [st - 1.0, -st - 1.0]
        f = tees[0] if self.n_t == 1 else ca.sum1(tees) / n_scen
        left = ev.left()  # iterations take one constraint evaluation, and line searches more
        max_iter = MAX_ITER if left is None else min(MAX_ITER, max(1, (left - 1) // 2))
        self.capped = max_iter < MAX_ITER
        self.solver = ca.nlpsol(
            "epigraph",
            "ipopt",
            {"x": ca.vertcat(zf, tees), "f": f, "g": ca.vertcat(*g)},
            {
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-10,
                "ipopt.constr_viol_tol": 1e-10,
                "ipopt.max_iter": max_iter,
                "ipopt.max_wall_time": max(1e-3, ev.seconds_left()),
                "ipopt.mu_strategy": "adaptive",
            },
        )

    def solve(self, z0: np.ndarray, at: Verified) -> tuple[np.ndarray, float, str]:
        """One solve from `z0`; the new z, the aggregated epigraph value, IPOPT's status."""
        ev = self.ev
        peaks = [s.objective / self.scale * 1.01 for s in at.scenarios]
        t0 = [max(peaks)] if self.n_t == 1 else peaks
        lbx = np.concatenate([ev.lo[ev.free], np.zeros(self.n_t)])
        ubx = np.concatenate([ev.hi[ev.free], np.full(self.n_t, np.inf)])
        sol = self.solver(
            x0=np.concatenate([z0, t0]),
            lbx=lbx,
            ubx=ubx,
            lbg=-np.inf,
            ubg=0.0,
        )
        stats = self.solver.stats()
        ev.count(int(stats.get("n_call_nlp_g", 0)) or 1)
        w = np.array(sol["x"]).ravel()
        return w[: ev.dim], float(sol["f"]) * self.scale, str(stats.get("return_status", "?"))
