"""Batched peaks of one subsystem for many absorber designs at once.

Under one-way coupling the base motion Y(t) of a subsystem does not depend on its absorber:
it is computed once as an exponential sum, and the response of every design follows from the
design's 4 x 4 eigen-decomposition. On a common coarse grid the shared exponents' part of a
whole chunk of designs is one real matrix product; compiled kernels (numba) add each design's
poles and, level by level (coarse, medium when the fine step is much shorter, fine), keep the
intervals whose bound reaches the best sample. Every local maximum of the fine samples that
may be the peak is refined on the exact derivatives. No design's true peak is left out by a
bound; the refinement's quadratic model leaves about 1e-9 (the benchmark's 20,000 designs
agree with the full-accuracy `solver.simulate` peaks to 1.2e-9; the tests hold them to 1e-4).
The kernels compile when this module is first imported and are cached beside it."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numba
import numpy as np
from numpy.typing import NDArray

from solver import closed_form
from solver.errors import SolverError
from solver.expsum import MAX_CONDITION, RESONANCE, ExpSum, Real, concat, exp_grid, re_matmul
from solver.models import QUANTITIES, Absorber, Coupling, Quantity, Scenario
from solver.peaks import segment_peaks
from solver.tolerances import (
    BATCH_COARSE_SAMPLES_PER_PERIOD,
    BATCH_MAX_GRID,
    FINE_TAIL,
    SAMPLES_PER_PERIOD,
    TAIL,
    samples,
)

#: Fine steps per coarse interval above which a medium level prunes the intervals first.
MEDIUM_ABOVE = 24
#: Lattice points per fine step where the refinement evaluates the exact derivatives.
LATTICE = 128
#: Bairstow iterations at most for a design's poles (LAPACK's where it does not converge).
BAIRSTOW_STEPS = 60
#: Coarse samples per block whose largest sample the search reads first.
BLOCK = 16
#: Base-motion terms below this fraction of the total amplitude are dropped.
PRUNE = 1e-10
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
    scenario : Scenario
        The scenario; its own absorber on that subsystem is replaced by each design.
    designs : array_like, shape (n, 3)
        (n, 3) absorber mass (kg), stiffness (N/m), damping (N s/m).
    subsystem : int
        Index of the subsystem carrying the absorber.
    quantities : iterable of str, optional
        Names from `solver.models.QUANTITIES` to compute (default: all).

    Returns
    -------
    Mapping from quantity name to an (n,) array of peak values ``max |x(t)|``.
    """
    d = np.asarray(designs, float)
    if d.ndim != 2 or d.shape[1] != 3:
        raise SolverError(f"`designs` must have shape (n, 3), got {d.shape}")
    if d.shape[0] > MAX_DESIGNS:
        raise SolverError(f"`designs` holds {d.shape[0]} rows; at most {MAX_DESIGNS} per call")
    if not np.isfinite(d).all() or (d[:, :2] <= 0).any() or (d[:, 2] < 0).any():
        raise SolverError("`designs`: mass and stiffness must be finite and > 0, damping >= 0")
    if not 0 <= subsystem < len(scenario.subsystems):
        raise SolverError(f"`subsystem` must index one of {len(scenario.subsystems)} subsystems")
    names = list(QUANTITIES if quantities is None else quantities)
    unknown = set(names) - set(QUANTITIES)
    if unknown:
        raise SolverError(f"`quantities`: unknown {sorted(unknown)}; choose from {QUANTITIES}")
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
    lam, V, Vinv, cond = _modes(sub.mass, sub.stiffness, sub.damping, d)
    bad = ~(cond <= MAX_CONDITION)
    if bad.any():
        slow = _one_by_one(scenario, d[bad], subsystem, dynamic)
        for k in dynamic:
            out[k][bad] = slow[k]
    segments = [
        _Segment.of(y, length, sub.mass, sub.stiffness, sub.damping) for _, length, y in bases
    ]
    # chunks of similar absorber frequency share grids that suit them; designs with a real
    # pole pair (one more term once conjugates are folded) apart from the others
    good = np.flatnonzero(~bad)
    terms = (lam[good].imag >= 0).sum(axis=1)
    order = good[np.lexsort((d[good, 1] / d[good, 0], terms))]
    for i in range(0, order.size, CHUNK):
        rows = order[i : i + CHUNK]
        res = _chunk(lam[rows], V[rows], Vinv[rows], segments, dynamic)
        for k in dynamic:
            out[k][rows] = res[k]
    return out


def _one_by_one(scn: Scenario, d: Real, j: int, names: list[str]) -> dict[str, Real]:
    """Fallback for two-way coupling and time integration: one simulation per design."""
    from solver.front import simulate

    out = {k: np.zeros(d.shape[0]) for k in names}
    for r, (m, k, c) in enumerate(d):
        res = simulate(scn.with_absorber(j, Absorber(mass=m, stiffness=k, damping=c)))
        for name in names:
            out[name][r] = getattr(res.subsystems[j].peaks, name).value
    return out


def _modes(
    m1: float, k1: float, c1: float, d: Real
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128], Real]:
    """Poles (n, 4), unit eigenvectors (n, 4, 4; column j for pole j), their inverses and 1-norm
    condition numbers (as `solver.expsum.Eigen.of` takes them; inf: defective) of the state
    matrices of the subsystem (mass `m1` kg, stiffness `k1` N/m, damping `c1` N s/m) with each
    absorber design in `d` (n, 3), state (X, X', Xa, Xa').

    The poles are the roots of the characteristic quartic, factored into two real quadratics
    by Bairstow's iteration (exact conjugate pairs, exactly real roots); LAPACK's eigenvalues
    where it does not converge. For a pole lam the absorber's equation gives the mode
    ``(X, Xa) = (ma lam**2 + ca lam + ka, ca lam + ka)``, the subsystem's
    ``(ca lam + ka, m1 lam**2 + (c1 + ca) lam + k1 + ka)``: the one that cancels less.
    """
    n = d.shape[0]
    lam, ok = np.empty((n, 4), np.complex128), np.empty(n, np.bool_)
    _quartic_poles(m1, k1, c1, d, lam, ok)
    if not ok.all():
        lam[~ok] = np.linalg.eigvals(_matrices(m1, k1, c1, d[~ok]))
    V, Vinv, cond = (
        np.empty((n, 4, 4), np.complex128),
        np.empty((n, 4, 4), np.complex128),
        np.empty(n),
    )
    _eigenvectors(m1, k1, c1, d, lam, V, Vinv, cond)
    return lam, V, Vinv, cond


def _matrices(m1: float, k1: float, c1: float, d: Real) -> Real:
    """State matrices (n, 4, 4) of the subsystem with each absorber design in `d` (n, 3)."""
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


@numba.njit("void(f8, f8, f8, f8[:, ::1], c16[:, ::1], b1[::1])", cache=True)
def _quartic_poles(
    m1: float, k1: float, c1: float, d: Real, lam: NDArray[np.complex128], ok: NDArray[np.bool_]
) -> None:  # pragma: no cover - compiled
    """Roots `lam` (n, 4) of ``det(M lam**2 + C lam + K) = 0`` for each design of `d`: the
    factor ``x**2 - u x - v`` by Bairstow's iteration from the lower undamped mode, then the
    quotient's. ``ok[i]`` is False where the iteration does not converge."""
    for i in range(d.shape[0]):
        ma, ka, ca = d[i, 0], d[i, 1], d[i, 2]
        top = m1 * ma  # monic quartic x**4 + a3 x**3 + a2 x**2 + a1 x + a0
        a3 = (m1 * ca + ma * (c1 + ca)) / top
        a2 = (m1 * ka + ma * (k1 + ka) + c1 * ca) / top
        a1 = (c1 * ka + ca * k1) / top
        a0 = k1 * ka / top
        mid = m1 * ka + ma * (k1 + ka)
        low = 2.0 * k1 * ka / (mid + np.sqrt(max(mid * mid - 4.0 * top * k1 * ka, 0.0)))
        u, v = -0.5 * (c1 + ca) / (m1 + ma), -low  # omega**2 of the lower undamped mode
        ok[i] = False
        for _ in range(BAIRSTOW_STEPS):
            b1 = a3 + u
            b2 = a2 + u * b1 + v
            b3 = a1 + u * b2 + v * b1
            b4 = a0 + u * b3 + v * b2
            e1 = b1 + u
            e2 = b2 + u * e1 + v
            e3 = b3 + u * e2 + v * e1
            det = e2 * e2 - e1 * e3
            if not (det != 0.0 and np.isfinite(det)):
                break
            du, dv = (b4 * e1 - b3 * e2) / det, (b3 * e3 - b4 * e2) / det
            u, v = u + du, v + dv
            if abs(du) <= 1e-15 * (abs(u) + np.sqrt(abs(v))) and abs(dv) <= 1e-15 * abs(v):
                ok[i] = True
                break
        b1 = a3 + u
        for j, (p, q) in enumerate(((-u, -v), (b1, a2 + u * b1 + v))):  # x**2 + p x + q
            disc = p * p - 4.0 * q
            if disc < 0.0:
                lam[i, 2 * j] = complex(-0.5 * p, 0.5 * np.sqrt(-disc))
                lam[i, 2 * j + 1] = complex(-0.5 * p, -0.5 * np.sqrt(-disc))
            else:
                r = -0.5 * (p + np.copysign(np.sqrt(disc), p))
                lam[i, 2 * j], lam[i, 2 * j + 1] = r, (q / r if r != 0.0 else 0.0)


@numba.njit(
    "void(f8, f8, f8, f8[:, ::1], c16[:, ::1], c16[:, :, ::1], c16[:, :, ::1], f8[::1])",
    cache=True,
)
def _eigenvectors(
    m1: float,
    k1: float,
    c1: float,
    d: Real,
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    cond: Real,
) -> None:  # pragma: no cover - compiled
    """Per design, the unit modes `V` for the poles `lam` (see `_modes`), their inverse by
    Gauss-Jordan elimination with partial pivoting and the 1-norm condition number (inf when
    singular)."""
    A = np.empty((4, 4), np.complex128)
    for i in range(d.shape[0]):
        ma, ka, ca = d[i, 0], d[i, 1], d[i, 2]
        for j in range(4):
            z = lam[i, j]
            both = ca * z + ka
            own, size = (ma * z + ca) * z + ka, abs(ma * z * z) + abs(ca * z) + ka
            sub = (m1 * z + c1 + ca) * z + k1 + ka
            sub_size = abs(m1 * z * z) + abs((c1 + ca) * z) + k1 + ka
            x, xa = (own, both) if abs(own) * sub_size >= abs(sub) * size else (both, sub)
            col = (x, z * x, xa, z * xa)
            norm = np.sqrt(sum([abs(c) ** 2 for c in col]))
            for r in range(4):
                V[i, r, j] = col[r] / norm
        A[:] = V[i]
        inv = Vinv[i]
        inv[:] = 0.0
        for r in range(4):
            inv[r, r] = 1.0
        singular = False
        for c in range(4):
            piv = c
            for r in range(c + 1, 4):
                if abs(A[r, c]) > abs(A[piv, c]):
                    piv = r
            if not abs(A[piv, c]) > 0.0:
                singular = True
                break
            for k in range(4):
                A[c, k], A[piv, k] = A[piv, k], A[c, k]
                inv[c, k], inv[piv, k] = inv[piv, k], inv[c, k]
            f = 1.0 / A[c, c]
            for k in range(4):
                A[c, k] *= f
                inv[c, k] *= f
            for r in range(4):
                if r != c:
                    g = A[r, c]
                    for k in range(4):
                        A[r, k] -= g * A[c, k]
                        inv[r, k] -= g * inv[c, k]
        norm_v = norm_i = 0.0
        for k in range(4):
            norm_v = max(norm_v, np.abs(V[i, :, k]).sum())
            norm_i = max(norm_i, np.abs(inv[:, k]).sum())
        cond[i] = np.inf if singular else norm_v * norm_i


def _pairs(g: ExpSum) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Basis of the particular response: each input term k with degrees p = 0..q_k."""
    if g.s.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    parent = np.repeat(np.arange(g.s.size), g.q + 1)
    first = np.cumsum(np.concatenate([[0], g.q[:-1] + 1]))
    degree = np.arange(parent.size) - np.repeat(first, g.q + 1)
    return parent, degree


@dataclass(frozen=True)
class _Segment:
    """What one segment of the base motion gives every design alike.

    The particular response's basis is each input term with its degrees, ``(s, qd)``
    (`parent`: the input term); `g` is the forcing of the subsystem's ``X'`` equation per
    input term, `fact` and `power` (the input term's degree less the basis') the factors of
    the repeated exponents' coefficients, `y_pairs` the base motion on the basis and `up` the
    derivative's coupling.
    """

    length: float
    s_in: NDArray[np.complex128]
    g: NDArray[np.complex128]
    parent: NDArray[np.int64]
    s: NDArray[np.complex128]
    qd: NDArray[np.int64]
    power: NDArray[np.int64]
    fact: Real
    y_pairs: NDArray[np.complex128]
    up: Real

    @classmethod
    def of(cls, y: ExpSum, length: float, m1: float, k1: float, c1: float) -> _Segment:
        """Segment of duration `length` (s) with base motion `y` (displacement, m), under the
        subsystem of mass `m1` (kg), stiffness `k1` (N/m) and damping `c1` (N s/m)."""
        both = _prune(concat(y, y.derivative()))
        parent, degree = _pairs(both)
        top = both.q[parent]
        return cls(
            length=length,
            s_in=both.s,
            g=both.a[0] * (k1 / m1) + both.a[1] * (c1 / m1),
            parent=parent,
            s=both.s[parent],
            qd=degree,
            power=top - degree,
            fact=np.array([_falling(int(q), int(p)) for q, p in zip(top, degree, strict=True)]),
            y_pairs=np.where(degree == top, both.a[0][parent], 0.0),
            up=_derivative_coupling(degree, parent),
        )


#: Each quantity's weights on the state (X, X', Xa, Xa'); acceleration: the velocity's derivative.
_OUTPUTS = {
    "displacement": np.array([1.0, 0, 0, 0]),
    "relative_displacement": np.array([1.0, 0, 0, 0]),
    "velocity": np.array([0.0, 1, 0, 0]),
    "acceleration": np.array([0.0, 1, 0, 0]),
    "absorber_stroke": np.array([-1.0, 0, 1, 0]),
}


def _chunk(
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    segments: list[_Segment],
    names: list[str],
) -> dict[str, Real]:
    """Peaks of `names` for designs whose state matrices have poles `lam` (n, 4),
    eigenvectors `V` (n, 4, 4) and their inverses `Vinv`, over the base motion's `segments`."""
    n = lam.shape[0]
    x0 = np.zeros((n, 4))
    best = {k: np.zeros(n) for k in names}
    for seg in segments:
        length, parent, qd = seg.length, seg.parent, seg.qd
        states = np.empty((4, n, qd.size), complex)  # particular state coefficients
        _particular(V, Vinv, lam, seg.s_in, seg.g, parent, seg.power, seg.fact, length, states)
        P = states.transpose(1, 0, 2)  # (n, 4, K')
        h = np.einsum("nij,nj->ni", Vinv, x0 - P[:, :, qd == 0].sum(axis=2).real)
        H = V * h[:, None, :]  # homogeneous: state i, pole j
        # one pole of each conjugate pair, doubled: the homogeneous part is real
        weight = np.where(lam.imag > 0, 2.0, np.where(lam.imag == 0, 1.0, 0.0))
        take = np.argsort(-weight, axis=1, kind="stable")[:, : int((weight > 0).sum(axis=1).max())]
        lam_f = np.take_along_axis(lam, take, axis=1)
        H_f = np.take_along_axis(H * weight[:, None, :], take[:, None, :], axis=2)
        states_h = H_f.transpose(1, 0, 2).copy()
        grids: dict[tuple[str, float, int], Grids] = {}
        for name in names:
            pc = _combine(_OUTPUTS[name], states)
            if name == "relative_displacement":
                pc -= seg.y_pairs[None, :]
            hist = _Histories(pc, _combine(_OUTPUTS[name], states_h), seg.s, qd, lam_f, seg.up)
            if name == "acceleration":
                hist = hist.derivative()
            best[name] = np.maximum(best[name], _channel_peaks(hist, length, grids))
        # state at the end of the segment, for the next one
        end_p = np.exp(seg.s * length) * np.power(length, qd)
        x0 = (P @ end_p).real + np.einsum("nij,nj->ni", H, np.exp(lam * length)).real
    return best


@numba.njit(
    "void(c16[:, :, ::1], c16[:, :, ::1], c16[:, ::1], c16[::1], c16[::1], i8[::1], i8[::1],"
    " f8[::1], f8, c16[:, :, ::1])",
    cache=True,
)
def _particular(
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    lam: NDArray[np.complex128],
    s_in: NDArray[np.complex128],
    g: NDArray[np.complex128],
    parent: NDArray[np.int64],
    power: NDArray[np.int64],
    fact: Real,
    length: float,
    out: NDArray[np.complex128],
) -> None:  # pragma: no cover - compiled
    """Particular response's state coefficients ``out[i, n, k]`` on the basis (`parent`: input
    term, ``power = top - degree``) for design n with eigenvectors `V`, their inverse `Vinv`
    and poles `lam`, under the forcing `g` of the ``X'`` equation at input exponents `s_in`:
    in modal coordinates ``g Vinv[:, 1] / (s - lam)`` (times ``(-1)**power fact /
    (s - lam)**power`` for repeated exponents), an exponent at a pole nudged to
    ``RESONANCE / length`` away (see the module)."""
    n, K = lam.shape[0], parent.size
    near = (RESONANCE / length) ** 2
    out[:] = 0.0
    for d in range(n):
        for j in range(4):
            f = Vinv[d, j, 1]
            for k in range(K):
                delta = s_in[parent[k]] - lam[d, j]
                size = delta.real**2 + delta.imag**2
                if size < near:
                    delta, size = RESONANCE / length + 0.0j, near
                c = f * g[parent[k]] * (delta.conjugate() / size)  # 1 / delta: one division
                if power[k] > 0:
                    c *= (-1.0) ** power[k] * fact[k] / delta ** power[k]
                for i in range(4):
                    out[i, d, k] += V[d, i, j] * c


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


def _combine(w: Real, states: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``sum_i w[i] states[i]``: one output of the states (4, n, ...), a new array."""
    (i, *rest) = np.flatnonzero(w)
    out = states[i] * w[i] if w[i] != 1.0 else states[i].copy()
    for j in rest:
        out += w[j] * states[j]
    return out


def _channel_peaks(
    hist: _Histories, length: float, grids: dict[tuple[str, float, int], Grids]
) -> Real:
    """Per design, ``max |x|`` of `hist` on ``[0, length]`` (s).

    A coarse grid resolves the terms below a cut rate; the rest is bounded by the sum of its
    amplitudes. `_search` samples finely the coarse intervals whose upper bound reaches the
    best coarse sample (through a medium level when the fine step is much shorter) and
    refines the best fine samples on the exact derivatives. `grids` keeps the exponential grids
    by (kind, step, count): the quantities of one segment share exponents, so each grid is
    built once.
    """
    pc, hc, s, qd, lam = hist.pc, hist.hc, hist.s, hist.qd, hist.lam
    rate_p = np.abs(s) + qd / length
    amp_p = np.abs(pc) * np.power(max(length, 1.0), qd)[None, :]
    amp_h = np.abs(hc)
    rate_h = np.abs(lam)
    total = amp_p.sum(axis=1) + amp_h.sum(axis=1)
    cut = _cut(amp_p, rate_p, amp_h, rate_h, TAIL * total)
    count = samples(length, cut, BATCH_COARSE_SAMPLES_PER_PERIOD, BATCH_MAX_GRID)
    h_c = length / (count - 1)
    # the coarse samples leave out the shared terms that `_margins` bounds by their amplitude
    # (rate h >= 4): |x| differs from the samples' by at most their sum, `drop`
    low = rate_p * h_c < 4.0
    if ("coarse", h_c, count) not in grids:
        E = exp_grid(s, h_c, count)
        powered = E * np.power.outer(h_c * np.arange(count), qd) if qd.any() else E
        grids["coarse", h_c, count] = E, powered[:, low]
    E, Ep = grids["coarse", h_c, count]  # (count, K): exp(s t); t**qd exp(s t) of the low terms
    ax = re_matmul(Ep, pc[:, low])  # (count, n): the shared basis' part; then |x|, with poles
    best = np.empty(ax.shape[1])
    blocks = np.empty((-(-count // BLOCK), ax.shape[1]))
    _add_poles_abs(ax, hc, lam, h_c, blocks, best)
    drop = (amp_p * ~low).sum(axis=1)
    # the fine step resolves all terms but a negligible tail (against a lower bound of the
    # peak); many fine samples per coarse interval: through a medium level, about the square
    # root as many per interval
    floor = np.maximum(best - drop, 0.0)
    fine = _cut(amp_p, np.abs(s.imag), amp_h, np.abs(lam.imag), FINE_TAIL * floor)
    steps = samples(h_c, fine, SAMPLES_PER_PERIOD, BATCH_MAX_GRID) - 1
    medium = round(np.sqrt(steps)) if steps > MEDIUM_ABOVE else 1
    per = int(np.ceil(steps / medium)) + 1
    h_m = h_c / medium
    h_f = h_m / (per - 1)
    M = _grid(grids, s, h_m, medium + 1) if medium > 1 else np.empty((0, s.size), complex)
    F = _grid(grids, s, h_f, per)
    d1 = hist.derivative()
    d2 = d1.derivative()
    out = np.empty(pc.shape[0])
    margin, margin_m, margin_f = _margins(amp_p, rate_p, amp_h, rate_h, np.array([h_c, h_m, h_f]))
    G = _lattice(grids, s, h_f)
    _search(
        ax, blocks, best, margin, margin_m, margin_f, E, M, F, G, s, qd, pc, d1.pc, d2.pc, hc, lam,
        h_c, h_m, h_f, length, out,
    )  # fmt: skip
    return out


def _grid(
    grids: dict[tuple[str, float, int], Grids], s: NDArray[np.complex128], h: float, count: int
) -> NDArray[np.complex128]:
    """``exp(s j h)`` for j < `count`, built once per chunk and segment."""
    if ("fine", h, count) not in grids:
        grids["fine", h, count] = (exp_grid(s, h, count),)
    return grids["fine", h, count][0]


def _lattice(
    grids: dict[tuple[str, float, int], Grids], s: NDArray[np.complex128], h: float
) -> NDArray[np.complex128]:
    """``exp(s m h / LATTICE)`` for ``|m| <= LATTICE``: where `_refine` evaluates."""
    if ("lattice", h, LATTICE) not in grids:
        step = h / LATTICE
        grids["lattice", h, LATTICE] = (exp_grid(s, step, 2 * LATTICE + 1) * np.exp(-s * h),)
    return grids["lattice", h, LATTICE][0]


@numba.njit("f8[:, ::1](f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[::1])", cache=True)
def _margins(
    amp_p: Real, rate_p: Real, amp_h: Real, rate_h: Real, steps: Real
) -> Real:  # pragma: no cover - compiled
    """Per step h of `steps` (s) and design, how far |x| may exceed the larger of two samples
    h apart: (len(steps), n).

    Split x into terms it resolves, whose chord error is at most ``h**2 / 8 max|x''|``, and the
    rest, which may add its amplitude at either sample and between: each term, of amplitude a
    and rate r (shared `amp_p` (n, K) at `rate_p`, each design's own `amp_h` at `rate_h`),
    counts with the smaller of ``a (r h)**2 / 8`` and ``2 a``.
    """
    n, K = amp_p.shape
    out = np.zeros((steps.size, n))
    for i in range(steps.size):
        h = steps[i]
        cost = np.minimum((rate_p * h) ** 2 / 8.0, 2.0)
        for d in range(n):
            acc = 0.0
            for k in range(K):
                acc += amp_p[d, k] * cost[k]
            for p in range(amp_h.shape[1]):
                acc += amp_h[d, p] * min((rate_h[d, p] * h) ** 2 / 8.0, 2.0)
            out[i, d] = acc
    return out


#: `_search`'s signature: coarse samples and bounds, grids, basis, coefficients, steps, count
_SEARCH = (
    "void(f8[:, ::1], f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[::1], c16[:, ::1], c16[:, ::1],"
    " c16[:, ::1], c16[:, ::1], c16[::1], i8[::1], c16[:, ::1], c16[:, ::1], c16[:, ::1],"
    " c16[:, ::1], c16[:, ::1], f8, f8, f8, f8, f8[::1])"
)
#: Pole samples between exact exponentials in the kernels' recurrences (bounds the rounding).
RESTART = 64


@numba.njit("void(f8[:, ::1], c16[:, ::1], c16[:, ::1], f8, f8[:, ::1], f8[::1])", cache=True)
def _add_poles_abs(
    x: Real,
    hc: NDArray[np.complex128],
    lam: NDArray[np.complex128],
    h: float,
    blocks: Real,
    best: Real,
) -> None:  # pragma: no cover - compiled
    """``x[i, n] = |x[i, n] + Re(hc[n] . exp(lam[n] i h))|`` in place; ``blocks[b, n]`` the
    largest over each `BLOCK` samples, ``best[n]`` over all (a NaN sticks). The exponentials
    advance by one product per sample, restarting from an exact one every `RESTART`
    samples."""
    count, n = x.shape
    P = hc.shape[1]
    zr, zi = np.empty((P, n)), np.empty((P, n))  # hc exp(lam t), pole-major
    step = np.exp(lam * h).T.copy()
    sr, si = step.real.copy(), step.imag.copy()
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
        top = blocks[i // BLOCK]
        if i % BLOCK == 0:
            top[:] = 0.0
        for d in range(n):
            v = abs(row[d])
            row[d] = v
            if v > top[d] or v != v:
                top[d] = v
    best[:] = 0.0
    for b in range(blocks.shape[0]):
        for d in range(n):
            v = blocks[b, d]
            if v > best[d] or v != v:
                best[d] = v


@numba.njit("Tuple((i8[::1], i8[::1]))(f8[:, ::1], f8[:, ::1], f8[::1], f8[::1])", cache=True)
def _reaching(
    ax: Real, blocks: Real, best: Real, margin: Real
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:  # pragma: no cover - compiled
    """Per design n, the coarse intervals ``[i, i + 1]`` whose bound
    ``max(ax[i, n], ax[i + 1, n]) + margin[n]`` reaches ``best[n]`` (a bound that is not a
    number reaches), in time order: ``starts[offsets[n]:offsets[n + 1]]``. `blocks` holds the
    largest sample of each `BLOCK`: only the blocks that reach are read sample by sample. Each
    reaching sample opens its two intervals."""
    count, n = ax.shape
    offsets, at = np.zeros(n + 1, np.int64), np.zeros(n, np.int64)
    samples = np.empty(0, np.int64)
    for fill in (False, True):  # count each design's reaching samples, then list them
        for b in range(blocks.shape[0]):
            for d in range(n):
                if not blocks[b, d] + margin[d] < best[d]:
                    for i in range(b * BLOCK, min((b + 1) * BLOCK, count)):
                        if ax[i, d] + margin[d] < best[d]:
                            continue
                        if fill:
                            samples[at[d]] = i
                            at[d] += 1
                        else:
                            offsets[d + 1] += 1
        if not fill:
            offsets = np.cumsum(offsets)
            at, samples = offsets[:-1].copy(), np.empty(offsets[-1], np.int64)
    starts, out = np.empty(2 * samples.size, np.int64), np.zeros(n + 1, np.int64)
    m = 0
    for d in range(n):
        first = m
        for c in range(offsets[d], offsets[d + 1]):
            for w in range(samples[c] - 1, samples[c] + 1):
                if 0 <= w < count - 1 and (m == first or starts[m - 1] < w):
                    starts[m] = w
                    m += 1
        out[d + 1] = m
    return starts[:m], out


@numba.njit(cache=True)
def _refine(
    t: float,
    base: NDArray[np.complex128],
    G: NDArray[np.complex128],
    x0: float,
    xm: float,
    xp: float,
    h: float,
    length: float,
    qd: NDArray[np.int64],
    pc: NDArray[np.complex128],
    d1: NDArray[np.complex128],
    d2: NDArray[np.complex128],
    hc: NDArray[np.complex128],
    lam: NDArray[np.complex128],
) -> float:  # pragma: no cover - compiled
    """|x| at the peak near the sample `x0` at `t` (s) whose neighbours `h` (s) away are `xm`
    and `xp` (not a number: unknown), for ``x = Re(pc . t**qd exp(s t) + hc . exp(lam t))``
    with derivatives' coefficients `d1`, `d2`: from the vertex of the parabola through the
    three samples (else after one Newton step), the extremum of the local quadratic model on
    the exact derivatives. The basis is evaluated on a lattice around `t`: ``exp(s t)`` is
    `base`, ``G[L + m] = exp(s m h / L)`` for ``|m| <= L``."""
    L = (G.shape[0] - 1) // 2
    delta = h / L
    lo, hi = -min(L, int(np.floor(t / delta))), min(L, int(np.floor((length - t) / delta)))
    m, newton = 0, 1
    den = xm - 2.0 * x0 + xp
    if den * x0 < 0.0 and abs(xm - xp) <= -2.0 * np.sign(x0) * den:  # a vertex within h
        m = min(max(int(np.floor(0.5 * L * (xm - xp) / den + 0.5)), lo), hi)
        newton = 0
    for step in range(newton + 1):
        v = g = gg = 0.0
        tm = t + m * delta
        for k in range(qd.size):
            e = base[k] * G[L + m, k] * tm ** qd[k]
            v += (pc[k] * e).real
            g += (d1[k] * e).real
            gg += (d2[k] * e).real
        for p in range(lam.size):
            e = hc[p] * np.exp(lam[p] * tm)
            v += e.real
            e *= lam[p]
            g += e.real
            gg += (e * lam[p]).real
        dt = -g / gg if gg != 0.0 else np.nan
        if step < newton and np.isfinite(dt):  # a Newton step on x' = 0, to the lattice
            m = min(max(int(np.floor(dt / delta + 0.5)), lo), hi)
            continue
        # the extremum of the local quadratic model, when it is a maximum of |x| nearby
        if v * gg < 0.0 and abs(dt) <= h and 0.0 <= tm + dt <= length:
            v += 0.5 * g * dt
        return abs(v) if np.isfinite(v) else 0.0
    return 0.0


@numba.njit(cache=True)
def _pole_rows(FT: Real, K: int, lam: NDArray[np.complex128], h: float) -> None:  # pragma: no cover
    """Rows ``2 (K + p)``, ``2 (K + p) + 1`` of `FT`: ``Re, -Im exp(lam[p] j h)`` for its
    columns j, advanced by one product per sample and restarted every `RESTART`."""
    for p in range(lam.size):
        z, step = 1.0 + 0.0j, np.exp(lam[p] * h)
        for j in range(FT.shape[1]):
            if j % RESTART == 0:
                z = np.exp(lam[p] * (j * h))
            FT[2 * (K + p), j], FT[2 * (K + p) + 1, j] = z.real, -z.imag
            z *= step


@numba.njit(cache=True)
def _top(X: Real) -> float:  # pragma: no cover - compiled
    """``max |X|`` (0 for no samples)."""
    top = 0.0
    for w in range(X.shape[0]):
        for j in range(X.shape[1]):
            top = max(top, abs(X[w, j]))
    return top


@numba.njit(cache=True)
def _sample(
    Z: NDArray[np.complex128],
    FT: Real,
    qd: NDArray[np.int64],
    t0: NDArray[np.floating],
    h: float,
    ZT: Real,
    X: Real,
) -> None:  # pragma: no cover - compiled
    """``X[w, j] = Re(Z[w] . (t**qd) exp(. j h))`` for the rows w of `Z`: each window's
    samples from its start coefficients `Z` (terms of the shared basis, then poles), `FT` as
    built by `_search`, `t0` the windows' start times (s), for the powers ``t**qd`` of the
    basis. `ZT` is work space; both have at least as many rows as `Z`."""
    kw, R = Z.shape[0], 2 * Z.shape[1]
    for w in range(kw):
        for r in range(Z.shape[1]):
            ZT[w, 2 * r], ZT[w, 2 * r + 1] = Z[w, r].real, Z[w, r].imag
    K = qd.size
    if K == 0 or qd.max() == 0:
        np.dot(ZT[:kw], FT, X[:kw])
        return
    X[:kw] = 0.0  # t**q exp(s t) does not shift by a factor
    for w in range(kw):
        for j in range(FT.shape[1]):
            t = t0[w] + j * h
            for r in range(R):
                q = qd[r // 2] if r < 2 * K else 0
                X[w, j] += t**q * ZT[w, r] * FT[r, j]


@numba.njit(_SEARCH, cache=True)
def _search(
    ax: Real,
    blocks: Real,
    best: Real,
    margin: Real,
    medium_margin: Real,
    fine_margin: Real,
    E: NDArray[np.complex128],
    M: NDArray[np.complex128],
    F: NDArray[np.complex128],
    G: NDArray[np.complex128],
    s: NDArray[np.complex128],
    qd: NDArray[np.int64],
    pc: NDArray[np.complex128],
    d1: NDArray[np.complex128],
    d2: NDArray[np.complex128],
    hc: NDArray[np.complex128],
    lam: NDArray[np.complex128],
    h_c: float,
    h_m: float,
    h_f: float,
    length: float,
    out: Real,
) -> None:  # pragma: no cover - compiled; run by every batched evaluation
    """Fine search per design: ``out[n] = max |x_n|``.

    Design n's history is ``Re(pc[n] . t**qd exp(s t) + hc[n] . exp(lam[n] t))``, its
    derivatives' coefficients on the shared basis are `d1`, `d2`. `ax` (count, n) holds the
    magnitudes of coarse samples on step `h_c` (`E` holds ``exp(s i h_c)``) of the terms they
    resolve, `blocks` and `best` their maxima by `BLOCK` and over all; an interval whose larger
    end sample plus `margin` stays below `best` cannot hold the peak (`_margins` counts the
    unsampled terms twice). The others are sampled on step `h_m` (`M` holds ``exp(s j h_m)``
    across one coarse interval; no rows: no medium level), those of their medium intervals
    that may still hold it (bound `medium_margin`) on step `h_f` (`F` across one medium
    interval), all terms. Every local maximum of the fine samples within `fine_margin` of the
    best is refined on the exact derivatives (`_refine`).
    """
    n = ax.shape[1]
    K, P = s.size, hc.shape[1]
    # Re(F . z) = [Re F, -Im F] . [Re z, Im z]: the shared basis' rows, then each design's
    # poles, against each window's coefficients at its start
    FT = np.empty((2 * (K + P), F.shape[0]))
    FT[0 : 2 * K : 2], FT[1 : 2 * K : 2] = F.real.T, -F.imag.T
    MT = np.empty((2 * (K + P), M.shape[0]))
    MT[0 : 2 * K : 2], MT[1 : 2 * K : 2] = M.real.T, -M.imag.T
    per, pm = F.shape[0], M.shape[0]
    starts, offsets = _reaching(ax, blocks, best, margin)
    # work space, for the most windows of any design: coarse ones (a), medium ones (b)
    ca = max(1, np.diff(offsets).max())
    cb = ca * max(pm - 1, 1)
    Za, Ewa, t0a = (
        np.empty((ca, K + P), np.complex128),
        np.empty((ca, K), np.complex128),
        np.empty(ca),
    )
    Zb, Ewb, t0b = (
        np.empty((cb, K + P), np.complex128),
        np.empty((cb, K), np.complex128),
        np.empty(cb),
    )
    atb = np.empty(cb, np.int64)
    ZT, Xm, X = (
        np.empty((max(ca, cb), 2 * (K + P))),
        np.empty((ca, pm)),
        np.empty((max(ca, cb), per)),
    )
    base = np.empty(K, np.complex128)
    for d in range(n):
        if not np.isfinite(best[d]):
            out[d] = best[d]
            continue
        at = starts[offsets[d] : offsets[d + 1]]  # intervals on the current level's grid
        kw = at.size
        Z, Ew, t0 = Za[:kw], Ewa[:kw], t0a[:kw]  # exp(s t0) at each window's start t0
        for w in range(kw):
            t0[w] = at[w] * h_c
            for k in range(K):
                Ew[w, k] = E[at[w], k]
                Z[w, k] = pc[d, k] * Ew[w, k]
            for p in range(P):
                Z[w, K + p] = hc[d, p] * np.exp(lam[d, p] * t0[w])
        if pm > 0:  # the medium level: keep its intervals that may hold the peak
            _pole_rows(MT, K, lam[d], h_m)
            _sample(Z, MT, qd, t0, h_m, ZT, Xm)
            top = _top(Xm[:kw])
            keep = 0
            for w in range(kw):
                for j in range(pm - 1):
                    if not max(abs(Xm[w, j]), abs(Xm[w, j + 1])) + medium_margin[d] < top:
                        atb[keep], t0b[keep] = at[w] * (pm - 1) + j, t0[w] + j * h_m
                        for k in range(K):
                            Ewb[keep, k] = Ew[w, k] * M[j, k]
                            Zb[keep, k] = Z[w, k] * M[j, k]
                        for p in range(P):
                            Zb[keep, K + p] = hc[d, p] * np.exp(lam[d, p] * t0b[keep])
                        keep += 1
            kw = keep
            at, t0, Z, Ew = atb[:kw], t0b[:kw], Zb[:kw], Ewb[:kw]
        _pole_rows(FT, K, lam[d], h_f)
        _sample(Z, FT, qd, t0, h_f, ZT, X)
        top = _top(X[:kw])
        # refine every local maximum of the samples that may hold the peak: within the fine
        # margin of the best sample
        val = top
        for w in range(kw):
            for j in range(per):
                x0 = X[w, j]
                if abs(x0) + fine_margin[d] < top:
                    continue
                # its neighbours (adjacent windows share their end samples)
                xm = xp = np.nan
                if j > 0:
                    xm = X[w, j - 1]
                elif w > 0 and at[w - 1] == at[w] - 1:
                    xm = X[w - 1, per - 2]
                if j < per - 1:
                    xp = X[w, j + 1]
                elif w < kw - 1 and at[w + 1] == at[w] + 1:
                    xp = X[w + 1, 1]
                if abs(xm) > abs(x0) or abs(xp) > abs(x0):
                    continue
                for k in range(K):
                    base[k] = Ew[w, k] * F[j, k]
                t = t0[w] + j * h_f
                val = max(
                    val,
                    _refine(
                        t, base, G, x0, xm, xp, h_f, length, qd, pc[d], d1[d], d2[d], hc[d], lam[d]
                    ),
                )
        out[d] = val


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
        for j in range(P):  # this design's poles, the fastest first (insertion)
            own[j] = j
            v = j
            while v > 0 and rate_h[d, own[v - 1]] < rate_h[d, j]:
                own[v], v = own[v - 1], v - 1
            own[v] = j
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
            if rate <= cut:  # this design cannot raise the cut
                break
            if not acc <= limit[d]:
                cut = rate
                break
    return cut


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
