"""The poles and modes of many absorber designs at once (for `solver.batch`): the roots of
the characteristic quartic of `solver.dva` by Bairstow's iteration, and each pole's mode from
whichever equation of motion cancels less. Compiled kernels (numba)."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from solver import dva
from solver.dva import characteristic_compiled, dynamic_stiffness_compiled
from solver.expsum import Real

#: Bairstow iterations at most for a design's poles (LAPACK's where it does not converge).
BAIRSTOW_STEPS = 60


def modes(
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
        lam[~ok] = np.linalg.eigvals(matrices(m1, k1, c1, d[~ok]))
    V, Vinv, cond = (
        np.empty((n, 4, 4), np.complex128),
        np.empty((n, 4, 4), np.complex128),
        np.empty(n),
    )
    _eigenvectors(m1, k1, c1, d, lam, V, Vinv, cond)
    return lam, V, Vinv, cond


def matrices(m1: float, k1: float, c1: float, d: Real) -> Real:
    """State matrices (n, 4, 4) of the subsystem with each absorber design in `d` (n, 3)."""
    A = np.zeros((d.shape[0], 4, 4))
    for i, row in enumerate(dva.state_rows(m1, k1, c1, (d[:, 0], d[:, 1], d[:, 2]))):
        for j, entry in enumerate(row):
            A[:, i, j] = entry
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
        # monic quartic x**4 + a3 x**3 + a2 x**2 + a1 x + a0
        a3, a2, a1, a0 = characteristic_compiled(m1, k1, c1, ma, ka, ca)
        top = m1 * ma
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
    """Per design, the unit modes `V` for the poles `lam` (see `modes`), their inverse by
    Gauss-Jordan elimination with partial pivoting and the 1-norm condition number (inf when
    singular)."""
    A = np.empty((4, 4), np.complex128)
    for i in range(d.shape[0]):
        ma, ka, ca = d[i, 0], d[i, 1], d[i, 2]
        for j in range(4):
            z = lam[i, j]
            sub, both, own = dynamic_stiffness_compiled(z, m1, k1, c1, ma, ka, ca)
            size = abs(ma * z * z) + abs(ca * z) + ka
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
