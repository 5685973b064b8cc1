"""Batched peaks of one subsystem for many absorber designs at once.

Under one-way coupling the base motion Y(t) of a subsystem does not depend on its absorber:
it is computed once as an exponential sum, and the response of every design follows from the
design's 4 x 4 eigen-decomposition. On a common time grid the histories of a whole chunk of
designs are one real matrix product (the shared exponents) plus a stack of small ones (each
design's poles); the coarse samples and an amplitude bound pick the intervals that may hold a
peak, these are sampled finely, and the best fine sample is refined by Newton steps on the
exact derivatives. Accuracy: the benchmark's designs agree with the full-accuracy
`solver.simulate` peaks to about 1e-12; the tests hold them to 1e-4.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from solver import closed_form
from solver.expsum import MAX_CONDITION, RESONANCE, ExpSum, Real, concat, exp_grid, re_matmul
from solver.models import QUANTITIES, Absorber, Coupling, Quantity, Scenario
from solver.peaks import segment_peaks

#: Samples per period of the highest significant frequency in the fine windows.
SAMPLES_PER_PERIOD = 12
#: Samples per period of the cut rate on the coarse grid.
COARSE_SAMPLES_PER_PERIOD = 8
#: Base-motion terms below this fraction of the total amplitude are dropped.
PRUNE = 1e-10
#: Terms above the coarse grid's cut rate hold at most this fraction of a design's amplitude.
TAIL = 3e-2
#: The fine step resolves every term but a tail whose amplitudes sum to at most this fraction
#: of the design's best coarse sample (a lower bound of its peak): the error it may cause.
FINE_TAIL = 1e-6
#: Coarse intervals sampled finely per design at most (those whose bound reaches the best).
WINDOWS = 24
#: Newton steps on the exact derivatives.
NEWTON_STEPS = 3
#: Largest grid, coarse or fine.
MAX_GRID = 200_000
#: Designs evaluated together (bounds memory).
CHUNK = 256
#: Largest number of designs per call.
MAX_DESIGNS = 1_000_000


def batch_peaks(
    scenario: Scenario,
    designs: NDArray[np.floating],
    subsystem: int = 0,
    *,
    quantities: Iterable[Quantity] | None = None,
) -> Mapping[str, Real]:
    """Peaks of subsystem `subsystem` for every absorber design.

    Parameters
    ----------
    scenario : the scenario; its own absorber on that subsystem is replaced by each design.
    designs : (n, 3) absorber mass (kg), stiffness (N/m), damping (N s/m).
    subsystem : index of the subsystem carrying the absorber.
    quantities : names from `solver.models.QUANTITIES` to compute (default: all).

    Returns
    -------
    Mapping from quantity name to an (n,) array of peak values ``max |x(t)|``.
    """
    d = np.asarray(designs, float)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"`designs` must have shape (n, 3), got {d.shape}")
    if d.shape[0] > MAX_DESIGNS:
        raise ValueError(f"`designs` holds {d.shape[0]} rows; at most {MAX_DESIGNS} per call")
    if not np.isfinite(d).all() or (d[:, :2] <= 0).any() or (d[:, 2] < 0).any():
        raise ValueError("`designs`: mass and stiffness must be finite and > 0, damping >= 0")
    if not 0 <= subsystem < len(scenario.subsystems):
        raise ValueError(f"`subsystem` must index one of {len(scenario.subsystems)} subsystems")
    names = list(QUANTITIES if quantities is None else quantities)
    unknown = set(names) - set(QUANTITIES)
    if unknown:
        raise ValueError(f"`quantities`: unknown {sorted(unknown)}; choose from {QUANTITIES}")
    if scenario.coupling == Coupling.two_way or not closed_form.applies(scenario):
        return _one_by_one(scenario, d, subsystem, names)
    bases = closed_form.base_motions(scenario, subsystem)
    out = {k: np.zeros(d.shape[0]) for k in names}
    if "beam_deflection" in names:
        best = 0.0
        for _, length, y in bases:
            best = max(best, float(segment_peaks(y, length)[0][0]))
        out["beam_deflection"][:] = best
    dynamic = [k for k in names if k != "beam_deflection"]
    if not dynamic:
        return out
    # designs whose state matrix is (nearly) defective take the time-integration path
    sub = scenario.subsystems[subsystem]
    _, V = np.linalg.eig(_matrices(sub.mass, sub.stiffness, sub.damping, d))
    bad = ~(np.linalg.cond(V) <= MAX_CONDITION)
    if bad.any():
        slow = _one_by_one(scenario, d[bad], subsystem, dynamic)
        for k in dynamic:
            out[k][bad] = slow[k]
    # chunks of similar absorber frequency share grids that suit them
    order = np.flatnonzero(~bad)[np.argsort(d[~bad, 1] / d[~bad, 0])]
    for i in range(0, order.size, CHUNK):
        rows = order[i : i + CHUNK]
        res = _chunk(sub.mass, sub.stiffness, sub.damping, d[rows], bases, dynamic)
        for k in dynamic:
            out[k][rows] = res[k]
    return out


def _one_by_one(scn: Scenario, d: Real, j: int, names: list[str]) -> dict[str, Real]:
    """Fallback for two-way coupling and time integration: one simulation per design."""
    from solver.simulate import simulate

    out = {k: np.zeros(d.shape[0]) for k in names}
    for r, (m, k, c) in enumerate(d):
        subs = list(scn.subsystems)
        subs[j] = subs[j].model_copy(update={"absorber": Absorber(mass=m, stiffness=k, damping=c)})
        res = simulate(scn.model_copy(update={"subsystems": subs}))
        for name in names:
            out[name][r] = getattr(res.subsystems[j].peaks, name).value
    return out


def _matrices(m1: float, k1: float, c1: float, d: Real) -> Real:
    ma, ka, ca = d[:, 0], d[:, 1], d[:, 2]
    A = np.zeros((d.shape[0], 4, 4))
    A[:, 0, 1] = A[:, 2, 3] = 1.0
    A[:, 1, 0] = -(k1 + ka) / m1
    A[:, 1, 1] = -(c1 + ca) / m1
    A[:, 1, 2] = ka / m1
    A[:, 1, 3] = ca / m1
    A[:, 3, 0] = ka / ma
    A[:, 3, 1] = ca / ma
    A[:, 3, 2] = -ka / ma
    A[:, 3, 3] = -ca / ma
    return A


def _pairs(g: ExpSum) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Basis of the particular response: each input term k with degrees p = 0..q_k."""
    if g.s.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    parent = np.repeat(np.arange(g.s.size), g.q + 1)
    first = np.cumsum(np.concatenate([[0], g.q[:-1] + 1]))
    degree = np.arange(parent.size) - np.repeat(first, g.q + 1)
    return parent, degree


def _chunk(
    m1: float,
    k1: float,
    c1: float,
    d: Real,
    bases: list[tuple[float, float, ExpSum]],
    names: list[str],
) -> dict[str, Real]:
    n = d.shape[0]
    lam, V = np.linalg.eig(_matrices(m1, k1, c1, d))
    Vinv = np.linalg.inv(V)
    x0 = np.zeros((n, 4))
    best = {k: np.zeros(n) for k in names}
    W = {
        "displacement": np.array([1.0, 0, 0, 0]),
        "relative_displacement": np.array([1.0, 0, 0, 0]),
        "velocity": np.array([0.0, 1, 0, 0]),
        "acceleration": np.array([0.0, 1, 0, 0]),
        "absorber_stroke": np.array([-1.0, 0, 1, 0]),
    }
    for _, length, y in bases:
        both = _prune(concat(y, y.derivative()))
        g = both.a[0] * (k1 / m1) + both.a[1] * (c1 / m1)  # forcing of the X' equation
        parent, degree = _pairs(both)
        s, qd = both.s[parent], degree
        top = both.q[parent]
        f = Vinv[:, :, 1][:, :, None] * g[None, None, :]  # (n, 4, K)
        delta = both.s[None, None, :] - lam[:, :, None]
        tiny = np.abs(delta) * length < RESONANCE
        delta = np.where(tiny, RESONANCE / length, delta)  # resonance: nudged, see module
        power = top - qd
        fact = np.array([_falling(int(q), int(p)) for q, p in zip(top, qd, strict=True)])
        c = f[:, :, parent] * ((-1.0) ** power * fact) / delta[:, :, parent] ** (power + 1)
        P = np.einsum("nij,njk->nik", V, c)  # particular state coefficients (n, 4, K')
        h = np.einsum("nij,nj->ni", Vinv, x0 - P[:, :, qd == 0].sum(axis=2).real)
        H = V * h[:, None, :]  # homogeneous: state i, pole j
        y_pairs = np.where(qd == top, both.a[0][parent], 0.0)
        D = _derivative_matrix(s, qd, parent)
        grids: dict[tuple[float, int], tuple[NDArray[np.complex128], NDArray[np.complex128]]] = {}
        for name in names:
            pc = np.einsum("i,nik->nk", W[name], P)
            if name == "relative_displacement":
                pc = pc - y_pairs[None, :]
            hist = _Histories(pc, np.einsum("i,nij->nj", W[name], H), s, qd, lam, D)
            if name == "acceleration":
                hist = hist.derivative()
            best[name] = np.maximum(best[name], _channel_peaks(hist.folded(), length, grids))
        # state at the end of the segment, for the next one
        end_p = np.exp(s * length) * np.power(length, qd)
        x0 = (P @ end_p).real + np.einsum("nij,nj->ni", H, np.exp(lam * length)).real
    return best


@dataclass(frozen=True)
class _Histories:
    """One history per design: ``Re(pc . t**qd exp(s t) + hc . exp(lam t))``.

    `pc` (n, K) are coefficients on the basis ``(s, qd)`` shared by all designs; `hc` and `lam`
    (n, J) are each design's homogeneous coefficients and poles; ``coef' = D @ coef`` on the
    shared basis.
    """

    pc: NDArray[np.complex128]
    hc: NDArray[np.complex128]
    s: NDArray[np.complex128]
    qd: NDArray[np.int64]
    lam: NDArray[np.complex128]
    D: NDArray[np.complex128]

    def derivative(self) -> _Histories:
        """Time derivatives, exact."""
        return replace(self, pc=self.pc @ self.D.T, hc=self.hc * self.lam)

    def folded(self) -> _Histories:
        """Keep one pole of each conjugate pair, doubled: the homogeneous part is real."""
        weight = np.where(self.lam.imag > 0, 2.0, np.where(self.lam.imag == 0, 1.0, 0.0))
        order = np.argsort(-weight, axis=1, kind="stable")
        take = order[:, : int((weight > 0).sum(axis=1).max())]
        return replace(
            self,
            hc=np.take_along_axis(self.hc * weight, take, axis=1),
            lam=np.take_along_axis(self.lam, take, axis=1),
        )


def _channel_peaks(
    hist: _Histories,
    length: float,
    grids: dict[tuple[float, int], tuple[NDArray[np.complex128], NDArray[np.complex128]]],
) -> Real:
    """Per design, ``max |x|`` of `hist` on ``[0, length]`` (s).

    A coarse grid resolves the terms below a cut rate; the rest is bounded by the sum of its
    amplitudes. The `WINDOWS` coarse intervals with the highest upper bound are sampled finely,
    and the best fine sample is refined by Newton steps on the exact derivatives. `grids`
    keeps the basis and pole grids by (step, count): the quantities of one segment share
    exponents and poles, so each grid is built once.
    """
    pc, hc, s, qd, lam = hist.pc, hist.hc, hist.s, hist.qd, hist.lam
    n = pc.shape[0]
    rate_p = np.abs(s) + qd / length
    amp_p = np.abs(pc) * np.power(max(length, 1.0), qd)[None, :]
    amp_h = np.abs(hc)
    rate_h = np.abs(lam)
    total = amp_p.sum(axis=1) + amp_h.sum(axis=1)
    cut = _cut(amp_p, rate_p, amp_h, rate_h, TAIL * total)
    low_p, low_h = rate_p <= cut, rate_h <= cut
    tail = (amp_p * ~low_p).sum(axis=1) + (amp_h * ~low_h).sum(axis=1)
    count = _samples(length, cut, COARSE_SAMPLES_PER_PERIOD)
    h_c = length / (count - 1)
    # coarse histories, time first: (count, n)
    if (h_c, count) not in grids:
        grids[h_c, count] = _basis(s, qd, h_c, count), exp_grid(lam, h_c, count)
    Ep, Eh = grids[h_c, count]  # (count, K) and (count, n, poles)
    x = re_matmul(Ep, pc) + _re_poles(Eh, hc)
    ax = np.abs(x)
    best_coarse = ax.max(axis=0)
    # between two samples |x| stays below the larger one plus the chord error of the low
    # terms, h^2/8 max|x_low''|, plus the tail's amplitude at either end
    curv = ((amp_p * low_p) * rate_p**2).sum(axis=1) + ((amp_h * low_h) * rate_h**2).sum(axis=1)
    upper = np.maximum(ax[:-1], ax[1:]) + curv * h_c**2 / 8.0 + 2.0 * tail  # (count - 1, n)
    # every interval whose bound reaches the best sample may hold the peak
    win = _windows(upper, best_coarse)  # (n, k) interval indices
    k = win.shape[1]
    # fine samples in the chosen intervals, resolving all terms but a negligible tail
    fine = _cut(amp_p, np.abs(s.imag), amp_h, np.abs(lam.imag), FINE_TAIL * best_coarse)
    per = _samples(h_c, fine, SAMPLES_PER_PERIOD)
    h_f = h_c / (per - 1)
    t0 = win * h_c  # (n, k)
    if (h_f, per) not in grids:
        grids[h_f, per] = _basis(s, qd, h_f, per), exp_grid(lam, h_f, per)
    Bf, Ef = grids[h_f, per]  # (per, K) and (per, n, poles)
    if qd.any():
        tt = t0[:, :, None] + h_f * np.arange(per)  # (n, k, per)
        x_f = np.einsum("nk,nwfk->fnw", pc, _basis_at(s, qd, tt)).real
    else:  # the coarse grid holds exp(s t0): the windows' shifts cost no exponential
        shifted = pc[:, None, :] * Ep[win]
        x_f = re_matmul(Bf, shifted.reshape(n * k, -1)).reshape(per, n, k)
    hs = hc[:, None, :] * Eh[win, np.arange(n)[:, None]]  # (n, k, poles)
    # Re(Ef . hs) per design: a stack of small real products, (n, per, k) seen as (per, n, k)
    x_f += np.matmul(
        Ef.view(np.float64).transpose(1, 0, 2), _re_parts(hs).transpose(0, 2, 1)
    ).transpose(1, 0, 2)
    af = np.abs(x_f)  # (per, n, k)
    w = af.max(axis=0).argmax(axis=1)
    j = af[:, np.arange(n), w].argmax(axis=0)
    t = t0[np.arange(n), w] + h_f * j
    fine_best = af[j, np.arange(n), w]
    lo, hi = np.maximum(t - h_f, 0.0), np.minimum(t + h_f, length)
    d1 = hist.derivative()
    d2 = d1.derivative()
    for _ in range(NEWTON_STEPS):
        g, gg = _at([d1, d2], t)
        t = np.clip(t - np.where(gg != 0, g / np.where(gg != 0, gg, 1.0), 0.0), lo, hi)
    exact = np.abs(_at([hist], t)[0])
    return np.maximum.reduce([exact, fine_best, best_coarse])


def _windows(upper: Real, best: Real) -> NDArray[np.int64]:
    """Per design, the coarse intervals whose upper bound `upper` (intervals x designs)
    reaches its `best` sample, padded with its first one; at most `WINDOWS`, the highest
    bounds when more reach it. Shape (designs, k)."""
    reach = (upper >= best).T  # (n, intervals); the best sample's intervals always reach it
    counts = reach.sum(axis=1)
    k = int(counts.max())
    if k > WINDOWS or not counts.all():  # (no interval reaches a best that is not finite)
        k = max(1, min(WINDOWS, k))
        return np.argpartition(-upper.T, k - 1, axis=1)[:, :k]
    rows, cols = np.nonzero(reach)  # row-major: each design's intervals in order
    first = np.cumsum(counts) - counts
    win = np.repeat(cols[first][:, None], k, axis=1)
    win[rows, np.arange(rows.size) - first[rows]] = cols
    return win


def _at(hists: list[_Histories], t: Real) -> list[Real]:
    """Each of `hists` (histories of one basis and one set of poles, e.g. a history and its
    derivatives) for design n at its own time ``t[n]`` (s); the exponentials are shared."""
    bp = _basis_at(hists[0].s, hists[0].qd, t)
    eh = np.exp(hists[0].lam * t[:, None])
    return [(np.einsum("nk,nk->n", h.pc, bp) + np.einsum("nj,nj->n", h.hc, eh)).real for h in hists]


def _re_parts(c: NDArray[np.complex128]) -> Real:
    """Real coefficients ``[Re c, -Im c]`` interleaved on the last axis: with a complex array
    `e` viewed as float, ``e.view(float) . _re_parts(c)`` is ``Re(e . c)``."""
    out = np.empty((*c.shape[:-1], 2 * c.shape[-1]))
    out[..., 0::2], out[..., 1::2] = c.real, -c.imag
    return out


def _re_poles(E: NDArray[np.complex128], h: NDArray[np.complex128]) -> Real:
    """``Re(sum_p E[t, n, p] h[n, p])``: each design's homogeneous part on a grid, (T, n)."""
    return np.einsum("tnj,nj->tn", E.view(np.float64), _re_parts(h))


def _basis_at(s: NDArray[np.complex128], qd: NDArray[np.int64], t: Real) -> NDArray[np.complex128]:
    """``t**q exp(s t)`` at times of any shape, with the term axis last."""
    e = np.exp(t[..., None] * s)
    if qd.any():
        e *= np.power(t[..., None], qd)
    return e


def _basis(
    s: NDArray[np.complex128], qd: NDArray[np.int64], step: float, n: int
) -> NDArray[np.complex128]:
    """``t**qd exp(s t)`` on ``t_j = j * step``, shape (n, K)."""
    e = exp_grid(s, step, n)
    if qd.any():
        e *= np.power.outer(step * np.arange(n), qd)
    return e


def _cut(amp_p: Real, rate_p: Real, amp_h: Real, rate_h: Real, limit: Real) -> float:
    """Lowest rate (1/s) above which the amplitudes of each design's terms sum to at most its
    `limit` (per design)."""
    amp = np.concatenate([amp_p, amp_h], axis=1)
    rates = np.concatenate([np.broadcast_to(rate_p, amp_p.shape), rate_h], axis=1)
    order = np.argsort(rates, axis=1)
    a = np.take_along_axis(amp, order, axis=1)
    r = np.take_along_axis(rates, order, axis=1)
    above = np.cumsum(a[:, ::-1], axis=1)[:, ::-1]  # above[:, i]: terms i and higher
    ok = above <= limit[:, None]
    first = np.where(ok.any(axis=1), ok.argmax(axis=1), a.shape[1])
    cut = np.where(first > 0, r[np.arange(r.shape[0]), np.maximum(first - 1, 0)], 0.0)
    return float(cut.max())


def _samples(length: float, omega: float, per_period: int) -> int:
    return int(min(MAX_GRID, max(16, np.ceil(length * omega * per_period / (2 * np.pi)) + 1)))


def _derivative_matrix(
    s: NDArray[np.complex128], qd: NDArray[np.int64], parent: NDArray[np.int64]
) -> NDArray[np.complex128]:
    """``D`` with ``coef' = D @ coef`` for the time derivative in the pair basis."""
    K = s.size
    D = np.diag(s).astype(complex)
    for i in range(K):
        j = i + 1  # the next pair of the same parent has degree + 1
        if j < K and parent[j] == parent[i]:
            D[i, j] = qd[j]
    return D


def _prune(e: ExpSum) -> ExpSum:
    amp = np.abs(e.a).max(axis=0)
    keep = amp >= PRUNE * amp.sum()
    return ExpSum(e.s[keep], e.q[keep], e.a[:, keep])


def _falling(q: int, p: int) -> float:
    """``q! / p!``."""
    out = 1.0
    for i in range(p + 1, q + 1):
        out *= i
    return out
