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
from optim.methods._base import Design, Outcome, better, design
from optim.twin import Twin

#: Sample re-refinement rounds per start at most.
ROUNDS = 6
#: Relative agreement of the epigraph with the verified peak that ends the rounds.
AGREEMENT = 1e-6
#: Samples whose |value| is below this fraction of the peak at the start are left out...
ACTIVE = 0.5
#: ...and added back when a solve lifts them above the epigraph, this many times at most.
ACTIVE_ROUNDS = 8
#: IPOPT iterations per solve at most.
MAX_ITER = 200


def run_ipopt(ev: Evaluator, starts: list[Design]) -> Outcome:
    """IPOPT from each start; every verified iterate is a candidate."""
    twin = Twin(ev.problem)
    candidates: list[Design] = []
    messages = []
    converged = False
    for start in starts:
        best, ok, msg = solve_from(ev, twin, start)
        candidates.append(best.design)
        converged |= ok
        messages.append(msg)
    return Outcome(candidates, converged, "; ".join(dict.fromkeys(messages)))


def solve_from(ev: Evaluator, twin: Twin, start: Design) -> tuple[Verified, bool, str]:
    """Rounds of IPOPT from `start`; the best verified design, convergence, IPOPT's word."""
    p = ev.problem
    limit = p.max_absorber_stroke
    z = ev.to_z(np.array(start))[0]
    best = ev.verify(start)
    current = best
    extra: list[list[float]] = [[] for _ in p.scenarios]
    status = "no solve"
    for _ in range(ROUNDS):
        for i, (t_obj, t_st) in enumerate(current.times):
            extra[i] += [t_obj, t_st]
        samples = [twin.grid(i, extra[i]) for i in range(len(p.scenarios))]
        channels = [p.objective] + (["absorber_stroke"] if limit is not None else [])
        fun = twin.function(channels, samples)
        owner = np.concatenate([np.full(s.global_times().size, i) for i, s in enumerate(samples)])
        z_new, epigraph, status = _active_solve(ev, fun, owner, z, current)
        v = ev.verify(design(ev.to_design(z_new)[0]))
        if better(v, best, limit):
            best = v
        close = abs(v.objective - epigraph) <= AGREEMENT * max(v.objective, 1e-300)
        z, current = z_new, v
        if close:
            return best, status.startswith("Solve_Succeeded") or "Acceptable" in status, status
    return best, False, f"{status}; samples still refining after {ROUNDS} rounds"


def _active_solve(
    ev: Evaluator, fun: ca.Function, owner: np.ndarray, z0: np.ndarray, at: Verified
) -> tuple[np.ndarray, float, str]:
    """Epigraph solves on the samples near the peaks, adding every sample found above them."""
    limit = ev.problem.max_absorber_stroke
    values = _values(ev, fun, z0)
    rows = _near_peaks(values[0], owner)
    srows = _near_peaks(values[1], np.zeros(owner.size, int)) if limit is not None else None
    z, epigraph, status = z0, at.objective, "no solve"
    for _ in range(ACTIVE_ROUNDS):
        z, epigraph, status = _solve(ev, fun, owner, z, at, rows, srows)
        values = _values(ev, fun, z)
        above = _above(values[0], owner, rows)
        more = np.setdiff1d(above, rows)
        if limit is not None and srows is not None:
            extra_s = np.setdiff1d(np.flatnonzero(np.abs(values[1]) > limit * (1 + 1e-9)), srows)
            srows = np.union1d(srows, extra_s)
            more = np.union1d(more, extra_s)
        if more.size == 0:
            break
        rows = np.union1d(rows, above)
    return z, epigraph, status


def _values(ev: Evaluator, fun: ca.Function, z: np.ndarray) -> list[np.ndarray]:
    return [np.array(v).ravel() for v in fun.call([_full(ev, z)])]


def _near_peaks(x: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """Rows whose |x| is at least `ACTIVE` of their scenario's peak."""
    keep = np.zeros(x.size, bool)
    for i in np.unique(owner):
        mine = owner == i
        keep |= mine & (np.abs(x) >= ACTIVE * np.abs(x[mine]).max())
    return np.flatnonzero(keep)


def _above(x: np.ndarray, owner: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Rows of each scenario where |x| exceeds the peak over that scenario's chosen rows."""
    out = []
    for i in np.unique(owner):
        mine = np.flatnonzero(owner == i)
        chosen = np.intersect1d(mine, rows)
        top = np.abs(x[chosen]).max() if chosen.size else 0.0
        out.append(mine[np.abs(x[mine]) > top * (1 + 1e-9)])
    return np.concatenate(out) if out else np.zeros(0, int)


def _solve(
    ev: Evaluator,
    fun: ca.Function,
    owner: np.ndarray,
    z0: np.ndarray,
    at: Verified,
    rows: np.ndarray,
    srows: np.ndarray | None,
) -> tuple[np.ndarray, float, str]:
    """One epigraph NLP on sample `rows` (stroke: `srows`) from `z0`."""
    p = ev.problem
    limit = p.max_absorber_stroke
    n_scen = len(p.scenarios)
    scale = max(at.objective, 1e-300)
    zf = ca.MX.sym("z", ev.dim)
    parts, k = [], 0
    for i in range(3):
        if ev.free[i]:
            parts.append(zf[k])
            k += 1
        else:
            parts.append(ca.MX(float(ev.lo[i])))
    z_full = ca.vertcat(*parts)
    outs = fun.call([z_full])
    x = outs[0][rows.tolist()] / scale
    n_t = 1 if p.aggregate == "max" else n_scen
    tees = ca.MX.sym("t", n_t)
    select = np.zeros((rows.size, n_t))
    select[np.arange(rows.size), 0 if n_t == 1 else owner[rows]] = 1.0
    tt = ca.mtimes(ca.DM(select), tees)
    g = [x - tt, -x - tt]
    if limit is not None:
        assert srows is not None
        st = outs[1][srows.tolist()] / limit
        g += [st - 1.0, -st - 1.0]
    gg = ca.vertcat(*g)
    f = tees[0] if p.aggregate == "max" else ca.sum1(tees) / n_scen
    w = ca.vertcat(zf, tees)
    remaining = max(1e-3, p.time_limit * ev.remaining())
    solver = ca.nlpsol(
        "epigraph",
        "ipopt",
        {"x": w, "f": f, "g": gg},
        {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": MAX_ITER,
            "ipopt.max_wall_time": remaining,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.hessian_approximation": "limited-memory",
        },
    )
    t0 = (
        [max(s.objective for s in at.scenarios) / scale * 1.01]
        if p.aggregate == "max"
        else [s.objective / scale * 1.01 for s in at.scenarios]
    )
    lbx = np.concatenate([ev.lo[ev.free], np.zeros(len(t0))])
    ubx = np.concatenate([ev.hi[ev.free], np.full(len(t0), np.inf)])
    sol = solver(x0=np.concatenate([z0, t0]), lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=0.0)
    stats = solver.stats()
    ev.count(int(stats.get("n_call_nlp_g", 0)) or 1)
    wv = np.array(sol["x"]).ravel()
    return wv[: ev.dim], float(sol["f"]) * scale, str(stats.get("return_status", "unknown"))


def _full(ev: Evaluator, z: np.ndarray) -> np.ndarray:
    """All three log parameters from the free ones."""
    out = ev.lo.copy()
    out[ev.free] = z
    return out
