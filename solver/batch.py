"""Batched peaks of one subsystem for many absorber designs at once.

Under one-way coupling the base motion Y(t) of a subsystem does not depend on its absorber:
it is computed once as an exponential sum, and the response of every design follows from the
design's 4 x 4 eigen-decomposition. On a common coarse grid the shared exponents' part of a
whole chunk of designs is one real matrix product; compiled kernels (numba) add each design's
poles, pick the intervals whose amplitude bound reaches the best sample, sample those finely
and refine the best fine sample by Newton steps on the exact derivatives. Accuracy: the
benchmark's designs agree with the full-accuracy `solver.simulate` peaks to about 1e-13; the
tests hold them to 1e-4. The kernels compile when this module is first imported and are
cached beside it."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numba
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
FINE_TAIL = 1e-5
#: Coarse intervals sampled finely per design at most (those whose bound reaches the best).
WINDOWS = 24
#: Newton steps on the exact derivatives.
NEWTON_STEPS = 2
#: Largest grid, coarse or fine.
MAX_GRID = 200_000
#: Designs evaluated together (bounds memory).
CHUNK = 256
#: Largest number of designs per call.
MAX_DESIGNS = 1_000_000

#: Exponential grids shared by the quantities of one chunk and segment.
Grids = tuple[NDArray[np.complex128], ...]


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
    lam, V = np.linalg.eig(_matrices(sub.mass, sub.stiffness, sub.damping, d))
    try:
        Vinv = np.linalg.inv(V)
    except np.linalg.LinAlgError:  # an exactly defective one: each design on its own
        Vinv = np.array([np.linalg.pinv(v) for v in V])
    # 1-norm condition number, as `solver.expsum.Eigen.of` takes it
    cond = np.abs(V).sum(axis=1).max(axis=1) * np.abs(Vinv).sum(axis=1).max(axis=1)
    bad = ~(cond <= MAX_CONDITION)
    if bad.any():
        slow = _one_by_one(scenario, d[bad], subsystem, dynamic)
        for k in dynamic:
            out[k][bad] = slow[k]
    # chunks of similar absorber frequency share grids that suit them
    order = np.flatnonzero(~bad)[np.argsort(d[~bad, 1] / d[~bad, 0])]
    for i in range(0, order.size, CHUNK):
        rows = order[i : i + CHUNK]
        res = _chunk(
            sub.mass, sub.stiffness, sub.damping, lam[rows], V[rows], Vinv[rows], bases, dynamic
        )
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
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    bases: list[tuple[float, float, ExpSum]],
    names: list[str],
) -> dict[str, Real]:
    """Peaks of `names` for designs whose state matrices have poles `lam` (n, 4),
    eigenvectors `V` (n, 4, 4) and their inverses `Vinv`, on the subsystem of mass `m1` (kg),
    stiffness `k1` (N/m) and damping `c1` (N s/m) over the base motion's segments `bases`."""
    n = lam.shape[0]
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
        c = f[:, :, parent] / delta[:, :, parent]
        if power.any():  # repeated exponents: t**q exp(s t) inputs
            c *= (-1.0) ** power * fact / delta[:, :, parent] ** power
        P = V @ c  # particular state coefficients (n, 4, K')
        h = np.einsum("nij,nj->ni", Vinv, x0 - P[:, :, qd == 0].sum(axis=2).real)
        H = V * h[:, None, :]  # homogeneous: state i, pole j
        y_pairs = np.where(qd == top, both.a[0][parent], 0.0)
        up = _derivative_coupling(qd, parent)
        grids: dict[tuple[str, float, int], Grids] = {}
        for name in names:
            pc = np.einsum("i,nik->nk", W[name], P)
            if name == "relative_displacement":
                pc = pc - y_pairs[None, :]
            hist = _Histories(pc, np.einsum("i,nij->nj", W[name], H), s, qd, lam, up)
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
    (n, J) are each design's homogeneous coefficients and poles; on the shared basis the
    derivative's coefficients are ``coef'_i = s_i coef_i + up_i coef_(i+1)``.
    """

    pc: NDArray[np.complex128]
    hc: NDArray[np.complex128]
    s: NDArray[np.complex128]
    qd: NDArray[np.int64]
    lam: NDArray[np.complex128]
    up: Real

    def derivative(self) -> _Histories:
        """Time derivatives, exact."""
        pc = self.pc * self.s
        if self.up.any():
            pc[:, :-1] += self.pc[:, 1:] * self.up[:-1]
        return replace(self, pc=pc, hc=self.hc * self.lam)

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
    hist: _Histories, length: float, grids: dict[tuple[str, float, int], Grids]
) -> Real:
    """Per design, ``max |x|`` of `hist` on ``[0, length]`` (s).

    A coarse grid resolves the terms below a cut rate; the rest is bounded by the sum of its
    amplitudes. `_search` samples finely the coarse intervals whose upper bound reaches the
    best coarse sample and refines the best fine sample by Newton steps on the exact
    derivatives. `grids` keeps the exponential grids by (kind, step, count): the quantities of
    one segment share exponents and poles, so each grid is built once.
    """
    pc, hc, s, qd, lam = hist.pc, hist.hc, hist.s, hist.qd, hist.lam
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
    if ("coarse", h_c, count) not in grids:
        E = exp_grid(s, h_c, count)
        powered = E * np.power.outer(h_c * np.arange(count), qd) if qd.any() else E
        grids["coarse", h_c, count] = E, powered
    E, Ep = grids["coarse", h_c, count]  # (count, K): exp(s t) and t**qd exp(s t)
    ax = re_matmul(Ep, pc)  # (count, n): the shared basis' part; then |x|, with the poles
    best = np.empty(ax.shape[1])
    _add_poles_abs(ax, hc, lam, h_c, best)
    # between two samples |x| stays below the larger one plus the chord error of the low
    # terms, h^2/8 max|x_low''|, plus the tail's amplitude at either end
    curv = ((amp_p * low_p) * rate_p**2).sum(axis=1) + ((amp_h * low_h) * rate_h**2).sum(axis=1)
    margin = curv * h_c**2 / 8.0 + 2.0 * tail
    # the fine step resolves all terms but a negligible tail
    fine = _cut(amp_p, np.abs(s.imag), amp_h, np.abs(lam.imag), FINE_TAIL * best)
    per = _samples(h_c, fine, SAMPLES_PER_PERIOD)
    h_f = h_c / (per - 1)
    if ("fine", h_f, per) not in grids:
        grids["fine", h_f, per] = (exp_grid(s, h_f, per),)
    (F,) = grids["fine", h_f, per]
    d1 = hist.derivative()
    d2 = d1.derivative()
    out = np.empty(pc.shape[0])
    _search(
        ax, best, margin, E, F, s, qd, pc, d1.pc, d2.pc, hc, lam,
        h_c, h_f, length, WINDOWS, NEWTON_STEPS, out,
    )  # fmt: skip
    return out


#: `_search`'s signature: coarse samples and bounds, grids, basis, coefficients, steps, counts
_SEARCH = (
    "void(f8[:, ::1], f8[::1], f8[::1], c16[:, ::1], c16[:, ::1], c16[::1], i8[::1],"
    " c16[:, ::1], c16[:, ::1], c16[:, ::1], c16[:, ::1], c16[:, ::1], f8, f8, f8, i8, i8, f8[::1])"
)
#: Pole samples between exact exponentials in the kernels' recurrences (bounds the rounding).
RESTART = 64


@numba.njit("void(f8[:, ::1], c16[:, ::1], c16[:, ::1], f8, f8[::1])", cache=True)
def _add_poles_abs(
    x: Real, hc: NDArray[np.complex128], lam: NDArray[np.complex128], h: float, best: Real
) -> None:  # pragma: no cover - compiled
    """``x[i, n] = |x[i, n] + Re(hc[n] . exp(lam[n] i h))|`` in place, and ``best[n]`` the
    largest over i. The exponentials advance by one product per sample, restarting from an
    exact one every `RESTART` samples."""
    count, n = x.shape
    P = hc.shape[1]
    zr, zi = np.empty((P, n)), np.empty((P, n))  # hc exp(lam t), pole-major
    step = np.exp(lam * h).T.copy()
    sr, si = step.real.copy(), step.imag.copy()
    best[:] = 0.0
    for i in range(count):
        if i % RESTART == 0:
            z = (hc * np.exp(lam * (i * h))).T
            zr[:], zi[:] = z.real, z.imag
        row = x[i]
        for p in range(P):
            for d in range(n):
                row[d] += zr[p, d]
                r = zr[p, d] * sr[p, d] - zi[p, d] * si[p, d]
                zi[p, d] = zr[p, d] * si[p, d] + zi[p, d] * sr[p, d]
                zr[p, d] = r
        for d in range(n):
            v = abs(row[d])
            row[d] = v
            if v > best[d] or v != v:  # (a NaN sticks)
                best[d] = v


@numba.njit("i8[::1](f8[::1], f8, i8)", cache=True)
def _reaching(upper: Real, best: float, windows: int) -> NDArray[np.int64]:  # pragma: no cover
    """The intervals whose upper bound `upper` reaches the `best` sample, in time order (a bound
    or best that is not a number counts as reaching); the `windows` highest bounds when more
    do, or none."""
    n = upper.size
    reach = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if not upper[i] < best:
            reach[m] = i
            m += 1
    if 0 < m <= windows:
        return reach[:m]
    # the highest bounds, kept in descending order by insertion
    k = min(windows, n)
    top, at = np.empty(k), np.empty(k, np.int64)
    m = 0
    for i in range(n):
        u = np.inf if np.isnan(upper[i]) else upper[i]
        if m == k and not u > top[k - 1]:
            continue
        j = min(m, k - 1)
        while j > 0 and top[j - 1] < u:
            top[j], at[j] = top[j - 1], at[j - 1]
            j -= 1
        top[j], at[j] = u, i
        m = min(m + 1, k)
    return np.sort(at[:m])


@numba.njit(_SEARCH, cache=True)
def _search(
    ax: Real,
    best: Real,
    margin: Real,
    E: NDArray[np.complex128],
    F: NDArray[np.complex128],
    s: NDArray[np.complex128],
    qd: NDArray[np.int64],
    pc: NDArray[np.complex128],
    d1: NDArray[np.complex128],
    d2: NDArray[np.complex128],
    hc: NDArray[np.complex128],
    lam: NDArray[np.complex128],
    h_c: float,
    h_f: float,
    length: float,
    windows: int,
    newton: int,
    out: Real,
) -> None:  # pragma: no cover - compiled; run by every batched evaluation
    """Fine search per design: ``out[n] = max |x_n|``.

    Design n's history is ``Re(pc[n] . t**qd exp(s t) + hc[n] . exp(lam[n] t))``, its
    derivatives' coefficients on the shared basis are `d1`, `d2`. `ax` (count, n) holds its
    coarse samples' magnitudes on step `h_c`, `best` their maximum and `margin` its bound on
    how far |x| may exceed the samples between them. The intervals that may hold the peak are
    sampled on step `h_f` (`F` holds ``exp(s j h_f)``, `E` ``exp(s i h_c)``), and the best
    sample is refined by `newton` Newton steps.
    """
    count, n = ax.shape
    per, K = F.shape
    P = hc.shape[1]
    # Re(F . z) = [Re F, -Im F] . [Re z, Im z]: the shared basis' rows, then each design's
    # poles, against each window's coefficients at its start
    FT = np.empty((2 * (K + P), per))
    FT[0 : 2 * K : 2], FT[1 : 2 * K : 2] = F.real.T, -F.imag.T
    ZT = np.empty((windows, 2 * (K + P)))
    powered = K > 0 and qd.max() > 0
    axt = np.ascontiguousarray(ax.T)
    upper = np.empty(count - 1)
    for d in range(n):
        if not np.isfinite(best[d]):
            out[d] = best[d]
            continue
        a = axt[d]
        for i in range(count - 1):
            upper[i] = max(a[i], a[i + 1]) + margin[d]
        reach = _reaching(upper, best[d], windows)
        kw = reach.size
        for p in range(P):  # exp(lam j h_f), restarted from an exact one every RESTART
            z, step = 1.0 + 0.0j, np.exp(lam[d, p] * h_f)
            for j in range(per):
                if j % RESTART == 0:
                    z = np.exp(lam[d, p] * (j * h_f))
                FT[2 * (K + p), j], FT[2 * (K + p) + 1, j] = z.real, -z.imag
                z *= step
        for w in range(kw):
            for k in range(K):
                c = pc[d, k] * E[reach[w], k]
                ZT[w, 2 * k], ZT[w, 2 * k + 1] = c.real, c.imag
            for p in range(P):
                c = hc[d, p] * np.exp(lam[d, p] * (reach[w] * h_c))
                ZT[w, 2 * (K + p)], ZT[w, 2 * (K + p) + 1] = c.real, c.imag
        if powered:  # t**q exp(s t) does not shift by a factor: one sample at a time
            X = np.zeros((kw, per))
            for w in range(kw):
                for j in range(per):
                    t = reach[w] * h_c + j * h_f
                    for r in range(2 * (K + P)):
                        q = qd[r // 2] if r < 2 * K else 0
                        X[w, j] += t**q * ZT[w, r] * FT[r, j]
        else:
            X = ZT[:kw] @ FT  # (windows, per)
        top, t_top = -1.0, 0.0
        for w in range(kw):
            for j in range(per):
                if abs(X[w, j]) > top:
                    top, t_top = abs(X[w, j]), reach[w] * h_c + j * h_f
        # Newton steps on x' = 0 within the best sample's neighbours
        t = t_top
        lo, hi = max(t - h_f, 0.0), min(t + h_f, length)
        for _ in range(newton):
            g = gg = 0.0
            for k in range(K):
                e = np.exp(s[k] * t) * t ** qd[k]
                g += (d1[d, k] * e).real
                gg += (d2[d, k] * e).real
            for p in range(P):
                e = hc[d, p] * lam[d, p] * np.exp(lam[d, p] * t)
                g += e.real
                gg += (e * lam[d, p]).real
            if gg != 0.0 and np.isfinite(g / gg):
                t = min(max(t - g / gg, lo), hi)
        v = 0.0
        for k in range(K):
            v += (pc[d, k] * np.exp(s[k] * t) * t ** qd[k]).real
        for p in range(P):
            v += (hc[d, p] * np.exp(lam[d, p] * t)).real
        out[d] = max(best[d], top, abs(v)) if np.isfinite(v) else max(best[d], top)


@numba.njit("f8(f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[::1])", cache=True)
def _cut(
    amp_p: Real, rate_p: Real, amp_h: Real, rate_h: Real, limit: Real
) -> float:  # pragma: no cover - compiled
    """Lowest rate (1/s) above which the amplitudes of each design's terms sum to at most its
    `limit` (per design): shared terms `amp_p` (n, K) at rates `rate_p` (K,), and each
    design's own, `amp_h` at `rate_h` (n, P)."""
    down = np.argsort(-rate_p)
    n, P = amp_h.shape
    cut = 0.0
    own = np.empty(P, np.int64)
    for d in range(n):
        own[:] = np.argsort(-rate_h[d])
        acc, i, j = 0.0, 0, 0
        while i < down.size or j < P:  # all terms, the fastest first, until the sum exceeds
            if j == P or (i < down.size and rate_p[down[i]] >= rate_h[d, own[j]]):
                acc += amp_p[d, down[i]]
                rate = rate_p[down[i]]
                i += 1
            else:
                acc += amp_h[d, own[j]]
                rate = rate_h[d, own[j]]
                j += 1
            if not acc <= limit[d]:
                cut = max(cut, rate)
                break
    return cut


def _samples(length: float, omega: float, per_period: int) -> int:
    return int(min(MAX_GRID, max(16, np.ceil(length * omega * per_period / (2 * np.pi)) + 1)))


def _derivative_coupling(qd: NDArray[np.int64], parent: NDArray[np.int64]) -> Real:
    """``up_i``: the derivative of pair i + 1 (``t**q exp(s t)``, q > 0) contributes
    ``q t**(q-1) exp(s t)`` to pair i, the next lower degree of the same term (0 at the end)."""
    up = np.zeros(qd.size)
    same = parent[1:] == parent[:-1]
    up[:-1] = np.where(same, qd[1:], 0)
    return up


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
