"""Many absorber designs on a base motion given step by step (for `solver.batch`).

Under ``moving_mass`` the base motion Y(t) of a one-way subsystem has no closed form: the
collocation (`solver.collocation.base_trace`) gives it as a quintic polynomial per step (Hermite
on Y, Y', Y'' at the step ends). Each design's 4-state subsystem answers a polynomial input
exactly: with its modes ``A = V diag(lam) V^-1`` the response to ``tau**p`` over a local time
tau is ``p! tau**(p+1) phi_(p+1)(lam tau)`` per mode, phi the exponential's phi-functions.
Each design is sampled within every step densely enough for its fastest pole; about every
local maximum that may hold a peak, the exact value, first and second derivative at the
neighbouring samples give quintic Hermite interpolants whose maximum refines it.
Compiled kernels (numba).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from solver.expsum import Real

#: Degree of the base motion's polynomial on a step (quintic Hermite).
DEGREE = 5
#: Largest phase (rad) of a design's fastest oscillation between two samples within a step
#: (18 a period): every lobe bracketed, and the quintic Hermite interpolation that refines a
#: peak errs by about ``SAMPLE_PHASE**6 / 46080`` (4e-8) of that oscillation.
SAMPLE_PHASE = 0.35
#: Local maxima refined per channel at most.
CANDIDATES = 4
#: Samples of the quintic Hermite interpolant on a sample interval when refining a peak.
HERMITE_SAMPLES = 64
#: Channels, in this order: displacement, velocity, acceleration, relative_displacement,
#: absorber_stroke (`solver.models.QUANTITIES` without the design-independent beam_deflection).
CHANNELS = ("displacement", "velocity", "acceleration", "relative_displacement", "absorber_stroke")


@dataclass(frozen=True)
class Trace:
    """A base motion step by step: steps of length `h` (s) starting at `t0` (s), on each
    ``Y(tau) = sum_p y[k, p] tau**p`` and the subsystem's input
    ``u = wy Y + wv Y' = sum_p u[k, p] tau**p`` (the weights of its velocity row)."""

    t0: Real
    h: Real
    y: Real
    u: Real


def hermite(h: Real, left: Real, right: Real) -> Real:
    """Quintic Hermite coefficients (K, 6) in local time of each step of length `h` (K,) from
    the value, first and second derivative at its ends, `left` and `right` (3, K)."""
    # in u = tau / h: p(u) = sum a_k u**k with p, p', p'' given at 0 and 1
    M = np.array(
        [
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, 1, 1, 1, 1, 1],
            [0, 1, 2, 3, 4, 5],
            [0, 0, 2, 6, 12, 20],
        ],
        float,
    )
    rhs = np.stack([left[0], h * left[1], h**2 * left[2], right[0], h * right[1], h**2 * right[2]])
    a = np.linalg.solve(M, rhs).T  # (K, 6) in powers of u
    return a / np.power.outer(h, np.arange(DEGREE + 1))


def stepped_peaks(
    A: Real, lam: NDArray[np.complex128], V: NDArray[np.complex128], Vinv: NDArray[np.complex128],
    trace: Trace,
) -> tuple[Real, Real]:  # fmt: skip
    """Peaks (n, len(CHANNELS)) of every design with state matrix `A` (n, 4, 4), its poles
    `lam` (n, 4), eigenvectors `V` and their inverses (n, 4, 4), over `trace`; and their
    times (s)."""
    out = np.zeros((A.shape[0], len(CHANNELS)))
    when = np.zeros_like(out)
    _designs(
        np.ascontiguousarray(A), np.ascontiguousarray(lam), np.ascontiguousarray(V),
        np.ascontiguousarray(Vinv), np.ascontiguousarray(trace.t0), trace.h,
        np.ascontiguousarray(trace.y), np.ascontiguousarray(trace.u), out, when,
    )  # fmt: skip
    return out, when


@numba.njit(cache=True)
def _phis(z: complex, out: NDArray[np.complex128]) -> None:  # pragma: no cover - compiled
    """``phi_k(z) = sum_j z**j / (j + k)!`` for k = 0 .. out.size - 1 into `out`: the series
    and backward recurrence for small |z|, forward recurrence from exp(z) beyond."""
    P = out.size - 1
    if abs(z) < 4.0:
        # phi_P by its series, then phi_(k-1) = z phi_k + 1/(k-1)!
        term = 1.0 + 0.0j
        fact = 1.0
        for i in range(1, P + 1):
            fact *= i
        term = term / fact
        acc = term
        for j in range(1, 80):
            term = term * z / (j + P)
            acc += term
            if abs(term) < 1e-17 * abs(acc):
                break
        out[P] = acc
        inv = 1.0 / fact
        for k in range(P, 0, -1):
            inv *= k  # 1 / (k-1)!
            out[k - 1] = z * out[k] + inv
    else:
        out[0] = np.exp(z)
        inv = 1.0
        for k in range(1, P + 1):
            out[k] = (out[k - 1] - inv) / z
            inv /= k


@numba.njit(cache=True)
def _propagators(
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    tau: float,
    E: Real,
    T: Real,
) -> None:  # pragma: no cover - compiled
    """Over local time tau (s): ``E = exp(A tau)`` (4, 4) and T (DEGREE + 1, 4), row p the
    state reached from rest under an input ``tau**p`` on the velocity row."""
    ph = np.empty(DEGREE + 2, np.complex128)
    Ec = np.zeros((4, 4), np.complex128)
    Tc = np.zeros((DEGREE + 1, 4), np.complex128)
    for j in range(4):
        _phis(lam[j] * tau, ph)
        for a in range(4):
            for b in range(4):
                Ec[a, b] += V[a, j] * ph[0] * Vinv[j, b]
        fact = 1.0
        tp = tau
        for p in range(DEGREE + 1):
            if p > 0:
                fact *= p
                tp *= tau
            w = fact * tp * ph[p + 1] * Vinv[j, 1]
            for a in range(4):
                Tc[p, a] += V[a, j] * w
    for a in range(4):
        for b in range(4):
            E[a, b] = Ec[a, b].real
    for p in range(DEGREE + 1):
        for a in range(4):
            T[p, a] = Tc[p, a].real


@numba.njit(cache=True)
def _state(
    x0: Real, E: Real, T: Real, ucoef: Real, out: Real
) -> None:  # pragma: no cover - compiled
    """``out = E x0 + sum_p u_p T[p]``: the state after a local time."""
    for a in range(4):
        acc = 0.0
        for b in range(4):
            acc += E[a, b] * x0[b]
        for p in range(DEGREE + 1):
            acc += ucoef[p] * T[p, a]
        out[a] = acc


@numba.njit(cache=True)
def _jets(
    A: Real,
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    x0: Real,
    ycoef: Real,
    ucoef: Real,
    tau: float,
    out: Real,
) -> None:  # pragma: no cover - compiled
    """Each channel's value, first and second time derivative at local time tau of a step
    that starts in state x0, into `out` (len(CHANNELS), 3): exact (the state's derivatives
    from its equation ``x' = A x + e_1 u``, the input's from its polynomial)."""
    E = np.empty((4, 4))
    T = np.empty((DEGREE + 1, 4))
    _propagators(lam, V, Vinv, tau, E, T)
    x = np.empty(4)
    _state(x0, E, T, ucoef, x)
    Yd = np.zeros(3)  # Y and its first two derivatives at tau
    ud = np.zeros(3)  # u and its first two derivatives
    for p in range(DEGREE + 1):
        for r in range(3):
            if p >= r:
                f = 1.0
                for q in range(p - r + 1, p + 1):
                    f *= q
                Yd[r] += ycoef[p] * f * tau ** (p - r)
                ud[r] += ucoef[p] * f * tau ** (p - r)
    x1 = A @ x
    x1[1] += ud[0]
    x2 = A @ x1
    x2[1] += ud[1]
    x3 = A @ x2
    x3[1] += ud[2]
    out[0, 0], out[0, 1], out[0, 2] = x[0], x1[0], x2[0]
    out[1, 0], out[1, 1], out[1, 2] = x[1], x1[1], x2[1]
    out[2, 0], out[2, 1], out[2, 2] = x1[1], x2[1], x3[1]
    out[3, 0], out[3, 1], out[3, 2] = x[0] - Yd[0], x1[0] - Yd[1], x2[0] - Yd[2]
    out[4, 0], out[4, 1], out[4, 2] = x[2] - x[0], x1[2] - x1[0], x2[2] - x2[0]


@numba.njit(cache=True)
def _interval_peak(left: Real, right: Real, dt: float) -> tuple[float, float]:  # pragma: no cover
    """Largest |p| on an interval of length dt (s) of the quintic p matching value, first and
    second derivative `left` and `right` (3,) at its ends, and where (a fraction of dt):
    sampled, then a parabola through the best sample and its neighbours."""
    a0, a1, a2 = left[0], dt * left[1], 0.5 * dt * dt * left[2]
    b0, b1, b2 = right[0], dt * right[1], dt * dt * right[2]
    # p(s) = a0 + a1 s + a2 s^2 + c3 s^3 + c4 s^4 + c5 s^5 on s in [0, 1]
    r0 = b0 - a0 - a1 - a2
    r1 = b1 - a1 - 2.0 * a2
    r2 = b2 - 2.0 * a2
    c3 = 10.0 * r0 - 4.0 * r1 + 0.5 * r2
    c4 = -15.0 * r0 + 7.0 * r1 - r2
    c5 = 6.0 * r0 - 3.0 * r1 + 0.5 * r2
    n = HERMITE_SAMPLES
    best, at = -1.0, 0
    vals = np.empty(n + 1)
    for i in range(n + 1):
        x = i / n
        v = abs(a0 + x * (a1 + x * (a2 + x * (c3 + x * (c4 + x * c5)))))
        vals[i] = v
        if v > best:
            best, at = v, i
    where = at / n
    if 0 < at < n:
        y0, y1, y2 = vals[at - 1], vals[at], vals[at + 1]
        den = y0 - 2.0 * y1 + y2
        if den < 0.0:
            off = 0.5 * (y0 - y2) / den
            x = (at + off) / n
            v = abs(a0 + x * (a1 + x * (a2 + x * (c3 + x * (c4 + x * c5)))))
            if v > best:
                best, where = v, x
    return best, where


@numba.njit(cache=True)
def _designs(
    A: Real,
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    t0: Real,
    h: Real,
    ycoef: Real,
    ucoef: Real,
    out: Real,
    when: Real,
) -> None:  # pragma: no cover - compiled
    """Peaks of every design into `out` (n, len(CHANNELS)), their times (s) into `when`."""
    n, K, C = A.shape[0], h.size, len(CHANNELS)
    starts = np.empty((K + 1, 4))
    lo, mid, hi = np.empty((C, 3)), np.empty((C, 3)), np.empty((C, 3))
    margin = 1.0 - 2.0 * (1.0 - math.cos(0.5 * SAMPLE_PHASE))
    for d in range(n):
        rate = 0.0
        for j in range(4):
            rate = max(rate, abs(lam[d, j].imag))
        # samples per step: SAMPLE_PHASE of the fastest oscillation apart at most
        counts = np.empty(K, np.int64)
        total = 0
        for k in range(K):
            counts[k] = max(1, int(math.ceil(h[k] * rate / SAMPLE_PHASE)))  # noqa: RUF046
            total += counts[k]
        vals = np.empty((C, total))
        a10, a11, a12, a13 = A[d, 1, 0], A[d, 1, 1], A[d, 1, 2], A[d, 1, 3]
        x = np.zeros(4)
        y = np.zeros(4)
        starts[0] = x
        h_last, M = -1.0, 0
        E = np.empty((1, 4, 4))
        T = np.empty((1, DEGREE + 1, 4))
        taus = np.empty(1)
        r = 0
        for k in range(K):
            if counts[k] != M or abs(h[k] - h_last) > 1e-12 * h_last:
                h_last, M = h[k], counts[k]
                E = np.empty((M, 4, 4))
                T = np.empty((M, DEGREE + 1, 4))
                taus = np.empty(M)
                for i in range(M):
                    taus[i] = h[k] * (i + 1) / M
                    _propagators(lam[d], V[d], Vinv[d], taus[i], E[i], T[i])
            uc = ucoef[k]
            yc = ycoef[k]
            for i in range(M):  # `_state` and the channels of `_jets`, inlined: the hot loop
                Ei, Ti = E[i], T[i]
                for a in range(4):
                    acc = Ei[a, 0] * x[0] + Ei[a, 1] * x[1] + Ei[a, 2] * x[2] + Ei[a, 3] * x[3]
                    for p in range(DEGREE + 1):
                        acc += uc[p] * Ti[p, a]
                    y[a] = acc
                tau = taus[i]
                Y = yc[DEGREE]
                u = uc[DEGREE]
                for p in range(DEGREE - 1, -1, -1):
                    Y = Y * tau + yc[p]
                    u = u * tau + uc[p]
                vals[0, r] = abs(y[0])
                vals[1, r] = abs(y[1])
                vals[2, r] = abs(u + a10 * y[0] + a11 * y[1] + a12 * y[2] + a13 * y[3])
                vals[3, r] = abs(y[0] - Y)
                vals[4, r] = abs(y[2] - y[0])
                r += 1
            x[:] = y
            starts[k + 1] = x
        for c in range(C):
            best, at = 0.0, -1
            for q in range(total):
                if vals[c, q] > best:
                    best, at = vals[c, q], q
            top, t_top = best, 0.0
            if at >= 0:
                k, i = _locate(counts, at)
                t_top = t0[k] + h[k] * (i + 1) / counts[k]
            # local maxima within the margin, CANDIDATES largest, refined on both sides
            cand_v = np.full(CANDIDATES, -1.0)
            cand_q = np.full(CANDIDATES, -1)
            for q in range(total):
                v = vals[c, q]
                if v < margin * best:
                    continue
                if (q > 0 and vals[c, q - 1] > v) or (q + 1 < total and vals[c, q + 1] > v):
                    continue
                low = 0
                for e in range(CANDIDATES):
                    if cand_v[e] < cand_v[low]:
                        low = e
                if v > cand_v[low]:
                    cand_v[low], cand_q[low] = v, q
            for e in range(CANDIDATES):
                q = cand_q[e]
                if q < 0:
                    continue
                # sample q is the i-th of step k, at local time (i + 1) h / M: the quintics
                # on the sample intervals either side
                k, i = _locate(counts, q)
                dt = h[k] / counts[k]
                tau = dt * (i + 1)
                _jets(A[d], lam[d], V[d], Vinv[d], starts[k], ycoef[k], ucoef[k], tau, mid)
                _jets(A[d], lam[d], V[d], Vinv[d], starts[k], ycoef[k], ucoef[k], tau - dt, lo)
                v, frac = _interval_peak(lo[c], mid[c], dt)
                if v > top:
                    top, t_top = v, t0[k] + tau - dt + frac * dt
                if i + 1 < counts[k]:
                    _jets(A[d], lam[d], V[d], Vinv[d], starts[k], ycoef[k], ucoef[k], tau + dt, hi)
                    v, frac = _interval_peak(mid[c], hi[c], dt)
                    if v > top:
                        top, t_top = v, t0[k] + tau + frac * dt
                elif k + 1 < K:
                    dt1 = h[k + 1] / counts[k + 1]
                    _jets(
                        A[d], lam[d], V[d], Vinv[d], starts[k + 1], ycoef[k + 1], ucoef[k + 1],
                        dt1, hi,
                    )  # fmt: skip
                    v, frac = _interval_peak(mid[c], hi[c], dt1)
                    if v > top:
                        top, t_top = v, t0[k + 1] + frac * dt1
            out[d, c] = top
            when[d, c] = t_top


@numba.njit(cache=True)
def _locate(counts: NDArray[np.int64], q: int) -> tuple[int, int]:  # pragma: no cover
    """Step k and index i within it of sample q, steps holding `counts` samples each."""
    k = 0
    while q >= counts[k]:
        q -= counts[k]
        k += 1
    return k, q
