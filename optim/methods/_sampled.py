"""The gradient-based methods on a general problem: several absorbers tuned together, beam
absorbers, station objectives and limits (`DesignProblem.general`).

The casadi twin (`optim.twin`) is v1's: one absorber's 4 x 4 system on a base motion apart
from it. Here the values are the closed form's own, of the whole placed scenario (two-way
coupling and beam absorbers included), at a set of sample times: every peak time and rival
(`solver.peaks.peaks_and_contenders`) of the objective's and the limited channels of each
design verified so far, the set growing round after round as the twin's `Exchange` does. The
minimax is the same epigraph, ``min t  s.t.  -t <= x(t_k; z) <= t``, with the limits
``|x_l(t_k; z)| <= limit`` and ``sum(masses) <= max_total_absorber_mass``; its derivatives
are forward differences of the closed form (IPOPT with a quasi-Newton Hessian; SLP's
linearisation), ``3 x tuned + 1`` simulations a Jacobian.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import cvxpy as cp
import numpy as np

from optim.evaluate import Evaluator, ShareSpent, Stop, Targets, Verified, absorbers, place
from optim.methods._base import (
    STROKE_MARGIN,
    Design,
    Outcome,
    better,
    den_hartog_start,
    design,
    masses,
)
from optim.problem import FrontPoint
from solver import closed_form
from solver.expsum import ExpSum

#: Rounds (sample growth) per start at most.
ROUNDS = 10
#: Relative agreement of the sampled epigraph with the verified peak that ends the rounds.
AGREEMENT = 1e-6
#: IPOPT iterations per solve at most; a solve also ends after `ACCEPTABLE_ITER` iterations
#: at IPOPT's acceptable level (the round's samples are provisional: the verified peak, not
#: IPOPT's last digits, decides whether the rounds end).
MAX_ITER, ACCEPTABLE_ITER = 60, 3
#: Trust region of a round around its start, log units: largest (the first), smallest.
RADIUS_MAX, RADIUS_MIN = 4.0, 1e-3
#: SLP steps per round at most, and its initial and smallest trust region, log units.
SLP_STEPS, RHO0, RHO_MIN = 40, 0.3, 1e-7
#: Weight of the limits' relative excess against the scaled objective in SLP's merit.
PENALTY = 10.0


def why_not(ev: Evaluator) -> str | None:
    """Why the sampled closed form does not cover `ev`'s problem (None when it does)."""
    for i, scn in enumerate(ev.problem.scenarios):
        if not closed_form.applies(scn):
            return f"scenarios[{i}] has no closed form (its load model is simulated step by step)"
    return None


class Sampler:
    """Signed values of the objective's and the limited channels at the sample times.

    `values(z)` returns the objective's samples (scenarios in order; `owner` says whose) and
    the limited ones divided by their limits (feasible at most 1 in magnitude).
    """

    def __init__(self, ev: Evaluator) -> None:
        self.ev = ev
        self.times = [np.empty(0) for _ in ev.problem.scenarios]
        self.calls = 0
        self.owner = np.empty(0, dtype=np.int64)

    def add(self, at: Verified) -> None:
        """Add the peak times and rivals of the verified design `at`."""
        for i, t in enumerate(at.times):
            self.times[i] = np.union1d(self.times[i], t)
        self.owner = np.concatenate(
            [np.full(t.size, i, dtype=np.int64) for i, t in enumerate(self.times)]
        )

    def values(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Objective samples and limit ratios at `z` (log of the free variables)."""
        ev = self.ev
        p = ev.problem
        self.calls += 1
        d = design(ev.to_design(z)[0])
        obj, ratio = [], []
        for i, times in enumerate(self.times):
            s = place(p, i, d)
            tg = Targets.of(p, s, True)
            limits = [p.max_absorber_stroke] * len(tg.strokes) + [p.max_station_acceleration] * len(
                tg.accelerations
            )
            rows = [tg.objective] + [c for c, lim in zip(tg.limited, limits, strict=True) if lim]
            scale = np.array([1.0] + [lim for lim in limits if lim])
            x = _at(closed_form.segments(s), times, rows) / scale[:, None]
            obj.append(x[0])
            ratio.append(x[1:].ravel())
        return np.concatenate(obj), np.concatenate(ratio)


def _at(segs: list[closed_form.Segment], times: np.ndarray, rows: list[int]) -> np.ndarray:
    """Channels `rows` at global `times` (s), each in the segment holding it."""
    out = np.zeros((len(rows), times.size))
    starts = np.array([s.start for s in segs])
    which = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segs) - 1)
    for k in np.unique(which):
        mask = which == k
        o = segs[k].outputs
        out[:, mask] = ExpSum(o.s, o.q, o.a[rows])(times[mask] - segs[k].start)
    return out


def _mass_rows(ev: Evaluator) -> tuple[list[int], float]:
    """The free variables that are masses, and the fixed masses' sum, kg."""
    free = np.flatnonzero(ev.free)
    rows = [k for k, i in enumerate(free) if i % 3 == 0]
    fixed = float(sum(ev.fixed[i] for i in range(0, ev.free.size, 3) if not ev.free[i]))
    return rows, fixed


def run_sampled_ipopt(ev: Evaluator, starts: list[Design]) -> Outcome:
    """IPOPT rounds from each start; every start's best verified design is a candidate."""
    return _each(ev, starts, _ipopt_from)


def run_sampled_slp(ev: Evaluator, starts: list[Design]) -> Outcome:
    """SLP rounds from each start; every start's best verified design is a candidate."""
    return _each(ev, starts, _slp_from)


def _each(
    ev: Evaluator,
    starts: list[Design],
    run: Callable[[Evaluator, Design], tuple[Verified, bool, str]],
) -> Outcome:
    results = [run(ev, s) for s in starts]
    return Outcome(
        [r.design for r, _, _ in results],
        any(ok for _, ok, _ in results),
        "; ".join(dict.fromkeys(m for _, _, m in results)),
    )


class _Values(ca.Callback):
    """casadi's view of `Sampler.values`, derivatives by forward differences."""

    def __init__(self, sampler: Sampler, dim: int, n_obj: int, n_ratio: int) -> None:
        ca.Callback.__init__(self)
        self.sampler, self.dim, self.sizes = sampler, dim, (n_obj, n_ratio)
        self.construct("sampled", {"enable_fd": True, "fd_method": "forward"})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 2

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.dim, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.sizes[i], 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[np.ndarray]:
        obj, ratio = self.sampler.values(np.array(arg[0]).ravel())
        return [obj, ratio]


def _ipopt_from(
    ev: Evaluator, start: Design, mass_cap: float | None = None
) -> tuple[Verified, bool, str]:
    """Rounds of IPOPT on the sampled epigraph from `start`: the best verified design,
    convergence, IPOPT's word. `mass_cap` (kg) bounds the tuned absorbers' mass in all
    further than the problem does (pareto's ladder)."""
    p = ev.problem
    caps = [c for c in (p.max_total_absorber_mass, mass_cap) if c is not None]
    cap = min(caps) if caps else None
    sampler = Sampler(ev)
    best = current = ev.verify(start)
    z = ev.to_z(np.array(start))[0]
    lo, hi = ev.lo[ev.free], ev.hi[ev.free]
    radius, status = RADIUS_MAX, "no solve"
    n_scen = len(p.scenarios)
    n_t = 1 if p.aggregate == "max" else n_scen
    mass_rows, fixed_mass = _mass_rows(ev)
    for rounds in range(1, ROUNDS + 1):
        sampler.add(current)
        sampler.calls = 0  # (every simulation of the round counts: this one, the solve's)
        obj0, ratio0 = sampler.values(z)
        fun = _Values(sampler, ev.dim, obj0.size, ratio0.size)
        zs, ts = ca.MX.sym("z", ev.dim), ca.MX.sym("t", n_t)
        scale = max(best.objective, 1e-300)
        x, r = fun(zs)
        select = np.zeros((obj0.size, n_t))
        select[np.arange(obj0.size), 0 if n_t == 1 else sampler.owner] = 1.0
        tt = ca.mtimes(ca.DM(select), ts)
        g = [x / scale - tt, -x / scale - tt]
        if ratio0.size:
            g += [r / (1 - STROKE_MARGIN) - 1.0, -r / (1 - STROKE_MARGIN) - 1.0]
        if cap is not None and mass_rows:
            total = fixed_mass + ca.sum1(ca.vertcat(*[ca.exp(zs[k]) for k in mass_rows]))
            g.append(total / (cap * (1 - STROKE_MARGIN)) - 1.0)
        f = ts[0] if n_t == 1 else ca.sum1(ts) / n_t
        left = ev.left()
        iters = MAX_ITER if left is None else max(1, min(MAX_ITER, left // (ev.dim + 2)))
        solver = ca.nlpsol(
            "sampled",
            "ipopt",
            {"x": ca.vertcat(zs, ts), "f": f, "g": ca.vertcat(*g)},
            {
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-8,
                "ipopt.max_iter": iters,
                "ipopt.hessian_approximation": "limited-memory",
                "ipopt.acceptable_tol": 1e-6,
                "ipopt.acceptable_iter": ACCEPTABLE_ITER,
                "ipopt.max_wall_time": max(1e-3, ev.seconds_left()),
            },
        )
        t0 = [s.objective / scale * 1.01 for s in current.scenarios]
        box = (np.maximum(lo, z - radius), np.minimum(hi, z + radius))
        sol = solver(
            x0=np.concatenate([z, [max(t0)] if n_t == 1 else t0]),
            lbx=np.concatenate([box[0], np.zeros(n_t)]),
            ubx=np.concatenate([box[1], np.full(n_t, np.inf)]),
            lbg=-np.inf,
            ubg=0.0,
        )
        ev.count(max(sampler.calls, 1))
        status = str(solver.stats().get("return_status", "?"))
        w = np.array(sol["x"]).ravel()
        z_new, epigraph = w[: ev.dim], float(sol["f"]) * scale
        v = current = ev.verify(design(ev.to_design(z_new)[0]))
        gap = abs(v.objective - epigraph) / max(v.objective, 1e-300)
        gain = (best.objective - v.objective) / max(best.objective, 1e-300)
        if better(v, best) and (cap is None or v.mass <= cap * (1 + 1e-9)):
            best, z = v, z_new
            radius = min(2.0 * radius, RADIUS_MAX)
        else:
            radius = max(min(radius, float(np.abs(z_new - z).max())) / 2.0, RADIUS_MIN)
        # the samples hold the verified peak, and a round gains no more than that: converged
        # (a flat valley, two absorbers trading their tunings, may keep IPOPT iterating)
        if v is best and gap <= AGREEMENT and gain <= AGREEMENT and v.feasible():
            return best, True, f"sampled epigraph met the verified peak in {rounds} rounds"
    return best, False, f"{status}; samples still refining after {ROUNDS} rounds"


def _slp_from(ev: Evaluator, start: Design) -> tuple[Verified, bool, str]:
    """Rounds of trust-region SLP on the samples from `start`."""
    p = ev.problem
    sampler = Sampler(ev)
    best = current = ev.verify(start)
    z = ev.to_z(np.array(start))[0]
    lo, hi = ev.lo[ev.free], ev.hi[ev.free]
    mass_rows, fixed_mass = _mass_rows(ev)
    n_scen = len(p.scenarios)
    n_t = 1 if p.aggregate == "max" else n_scen
    h = 1e-6

    def merit(obj: np.ndarray, ratio: np.ndarray, zz: np.ndarray, scale: float) -> float:
        peaks = [np.abs(obj[sampler.owner == i]).max() for i in range(n_scen)]
        value = float(max(peaks) if n_t == 1 else np.mean(peaks)) / scale
        excess = [float(np.abs(ratio).max()) - 1.0] if ratio.size else []
        if p.max_total_absorber_mass is not None and mass_rows:
            mass = fixed_mass + float(np.exp(zz[mass_rows]).sum())
            excess.append(mass / p.max_total_absorber_mass - 1.0)
        return value + PENALTY * max(0.0, *excess) if excess else value

    for _ in range(ROUNDS):
        sampler.add(current)
        scale = max(best.objective, 1e-300)
        rho = RHO0
        obj, ratio = sampler.values(z)
        ev.count(1)
        m0 = merit(obj, ratio, z, scale)
        for _ in range(SLP_STEPS):
            cols = [sampler.values(z + h * e) for e in np.eye(ev.dim)]
            ev.count(ev.dim + 1)
            J = np.stack([(o - obj) / h for o, _ in cols], axis=1) / scale
            Jr = np.stack([(r - ratio) / h for _, r in cols], axis=1) if ratio.size else None
            d = cp.Variable(ev.dim)
            t = cp.Variable(n_t)
            slack = cp.Variable(nonneg=True)
            x = obj / scale
            cons = [cp.abs(d) <= rho, z + d >= lo, z + d <= hi]
            for i in range(n_scen):
                mine = sampler.owner == i
                cons.append(cp.abs(x[mine] + J[mine] @ d) <= (t[0] if n_t == 1 else t[i]))
            if Jr is not None:
                cons.append(cp.abs(ratio + Jr @ d) <= 1.0 - STROKE_MARGIN + slack)
            if p.max_total_absorber_mass is not None and mass_rows:
                m = np.exp(z[mass_rows])
                cons.append(
                    fixed_mass + m @ (1 + d[mass_rows]) <= p.max_total_absorber_mass + slack
                )
            goal = (t[0] if n_t == 1 else cp.sum(t) / n_t) + PENALTY * slack
            lp = cp.Problem(cp.Minimize(goal), cons)
            try:
                lp.solve(solver=cp.CLARABEL)
            except cp.SolverError:
                lp.solve(solver=cp.HIGHS)
            if d.value is None:
                rho /= 4
            else:
                trial = np.clip(z + np.asarray(d.value), lo, hi)
                o2, r2 = sampler.values(trial)
                ev.count(1)
                m2 = merit(o2, r2, trial, scale)
                predicted, gain = m0 - float(lp.value), m0 - m2
                if predicted > 0 and gain >= 0.1 * predicted:
                    z, obj, ratio, m0 = trial, o2, r2, m2
                    rho = min(2 * rho, 2.0) if gain >= 0.75 * predicted else rho
                else:
                    rho /= 4
                if 0 <= predicted <= 1e-12 * max(m0, 1e-300):
                    break
            if rho < RHO_MIN:
                break
        v = current = ev.verify(design(ev.to_design(z)[0]))
        if better(v, best):
            best = v
        gap = abs(v.objective - _peak(obj, sampler.owner, n_t))
        if v is best and gap <= AGREEMENT * v.objective and v.feasible():
            return best, True, "trust region closed"
        z = ev.to_z(np.array(best.design))[0]
    return best, False, f"samples still refining after {ROUNDS} rounds"


def _peak(obj: np.ndarray, owner: np.ndarray, n_t: int) -> float:
    """The sampled aggregate of the objective samples."""
    peaks = [np.abs(obj[owner == i]).max() for i in np.unique(owner)]
    return float(max(peaks) if n_t == 1 else np.mean(peaks))


#: Total masses on a general problem's pareto ladder.
LADDER = 6


def run_sampled_pareto(ev: Evaluator, starts: list[Design]) -> Outcome:
    """The front of the tuned absorbers' total mass against the objective: IPOPT under a
    ladder of total-mass caps across the mass bounds (from Den Hartog's tuning with the
    masses in their boxes' proportions, and from the previous cap's best); the front is every
    verified feasible design that no lighter one beats."""
    p = ev.problem
    lo, hi = sum(masses(ev, 0.0)), sum(masses(ev, 1.0))
    if p.max_total_absorber_mass is not None:
        hi = min(hi, p.max_total_absorber_mass)
    ladder = np.geomspace(lo, hi, LADDER) if hi > lo * (1 + 1e-9) else np.array([hi])
    middle = np.array(masses(ev, 0.5))
    stopped: Stop | None = None
    previous: Design | None = None
    for k, cap in enumerate(ladder):
        try:
            with ev.share(1.0 / (len(ladder) - k)):
                first = den_hartog_start(ev, [float(m) for m in middle * cap / middle.sum()])
                for s in [first] if previous is None else [first, previous]:
                    best, _, _ = _ipopt_from(ev, s, float(cap))
                    previous = best.design
        except ShareSpent:
            pass
        except Stop as stop:
            stopped = stop
            break
    pool = [v for v in ev.verified if v.feasible()]
    if not pool:
        raise stopped or Stop("no feasible design on the ladder")
    front: list[FrontPoint] = []
    least = np.inf
    for v in sorted(pool, key=lambda v: (v.mass, v.objective)):
        if v.objective < least:
            least = v.objective
            parts = absorbers(v.design)
            front.append(
                FrontPoint(
                    absorber=parts[0],
                    objective=v.objective,
                    absorbers=parts,
                    total_mass=v.mass,
                )
            )
    top = min(pool, key=lambda v: v.objective)
    message = f"front of {len(front)} designs over {len(ladder)} total-mass caps"
    if stopped is not None:
        message += f" ({stopped})"
    return Outcome([top.design], stopped is None, message, front, exhausted=stopped is not None)
