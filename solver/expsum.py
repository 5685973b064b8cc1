"""Exponential sums: the closed-form representation of every history on a segment.

A real signal on a segment's local time ``t in [0, L]`` is stored as

    x_c(t) = Re sum_k a[c, k] t**q[k] exp(s[k] t)

for channels ``c``. Only one of each complex-conjugate pair of terms is kept: a real linear
system maps ``Re u`` to ``Re`` of its response to ``u``, so the representation stays closed under
the operations used here (linear response, derivative, products with sinusoids).
Polynomial factors ``t**q`` appear only where an exponent meets a pole (resonance): the
analytic limit of the response.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from solver.errors import SolverError

Complex = NDArray[np.complex128]
Real = NDArray[np.float64]
Int = NDArray[np.int64]

#: Pairs with ``|s - lambda| * L`` below this are treated by the resonant series (analytic limit).
RESONANCE = 1e-5
#: Terms kept in the resonant series ``exp(delta t) = sum_n (delta t)^n / n!``.
_SERIES_TERMS = 3
#: Largest condition number of an eigenvector matrix the closed form accepts.
MAX_CONDITION = 1e8
#: Block of samples evaluated at once, to bound memory.
_BLOCK = 4096


@dataclass(frozen=True)
class ExpSum:
    """Channels of ``Re sum_k a[c, k] t**q[k] exp(s[k] t)``.

    Parameters
    ----------
    s : ndarray of complex, shape (K,)
        (K,) complex array, exponents, 1/s.
    q : ndarray of int, shape (K,)
        (K,) int array, polynomial degrees.
    a : ndarray of complex, shape (C, K)
        (C, K) complex array, coefficients in the channel's unit.
    """

    s: Complex
    q: Int
    a: Complex

    @staticmethod
    def zero(channels: int) -> ExpSum:
        """The zero signal on `channels` channels."""
        return ExpSum(np.zeros(0, complex), np.zeros(0, np.int64), np.zeros((channels, 0), complex))

    @property
    def channels(self) -> int:
        """Number of channels."""
        return int(self.a.shape[0])

    def basis(self, t: Real) -> Complex:
        """``t**q[k] exp(s[k] t)`` on times `t`, shape (K, T)."""
        e = np.exp(np.multiply.outer(self.s, t))
        if self.q.any():
            e *= np.power.outer(t, self.q).T
        return e

    def uniform(self, step: float, n: int, start: float = 0.0) -> Real:
        """Values on the uniform local grid ``t_j = start + j * step``, j < n, shape (C, n)."""
        if self.q.any():
            return self(start + step * np.arange(n))
        out = np.empty((n, self.channels))
        for i in range(0, n, _BLOCK):
            m = min(_BLOCK, n - i)
            a = self.a * np.exp(self.s * (start + i * step))
            out[i : i + m] = re_matmul(exp_grid(self.s, step, m), a)
        return out.T

    def __call__(self, t: NDArray[np.floating]) -> Real:
        """Values on local times `t` (s), shape (C, T)."""
        tt: Real = np.asarray(t, dtype=np.float64)
        out = np.empty((self.channels, tt.size))
        for i in range(0, tt.size, _BLOCK):
            tb = tt[i : i + _BLOCK]
            out[:, i : i + tb.size] = np.real(self.a @ self.basis(tb))
        return out

    def derivative(self) -> ExpSum:
        """Time derivative, exact."""
        lower = self.q > 0
        return ExpSum(
            np.concatenate([self.s, self.s[lower]]),
            np.concatenate([self.q, self.q[lower] - 1]),
            np.concatenate([self.a * self.s, self.a[:, lower] * self.q[lower]], axis=1),
        ).merged()

    def project(self, weights: NDArray[np.floating] | NDArray[np.complexfloating]) -> ExpSum:
        """Linear combinations of channels: ``weights @ channels``, weights of shape (C', C)."""
        return ExpSum(self.s, self.q, np.asarray(weights) @ self.a)

    def merged(self) -> ExpSum:
        """The same signal with equal ``(s, q)`` terms summed."""
        if self.s.size < 2:
            return self
        # complex values sort by real then imaginary part
        order = np.lexsort((self.q, self.s.imag, self.s.real)) if self.q.any() else self.s.argsort()
        s, q = self.s[order], self.q[order]
        new = np.empty(s.size, bool)
        new[0] = True
        np.not_equal(s[1:], s[:-1], out=new[1:])
        new[1:] |= q[1:] != q[:-1]
        if new.all():
            return self
        return ExpSum(
            s[new], q[new], np.add.reduceat(self.a[:, order], np.flatnonzero(new), axis=1)
        )


def exp_grid(s: Complex, step: float, n: int) -> Complex:
    """``exp(s t_j)`` on ``t_j = j * step``, j < n, for exponents `s` (K,): shape (n, K).

    Built by doubling, ``exp(s t_(j + m)) = exp(s t_j) exp(s m step)`` for m = 1, 2, 4, ...:
    about log2(n) complex exponentials per exponent instead of n (a complex exponential costs
    twenty products), and each value carries at most log2(n) + 1 roundings. Factors below
    ``exp(-350)`` are flushed to 0: a product of two such factors stays a normal number
    (subnormal operands slow floating-point arithmetic a hundredfold). Compiled (numba).
    """
    return _exp_grid(np.ascontiguousarray(s, complex), float(step), int(n))


@numba.njit("c16[:, ::1](c16[::1], f8, i8)", cache=True)
def _exp_grid(s: Complex, step: float, n: int) -> Complex:  # pragma: no cover - compiled
    out = np.empty((n, s.size), np.complex128)
    if n == 0:
        return out
    out[0] = 1.0
    factor = np.empty(s.size, np.complex128)
    m = 1
    while m < n:
        for k in range(s.size):
            z = s[k] * (step * m)
            factor[k] = 0.0 if z.real < -350.0 else np.exp(z)
        for j in range(min(m, n - m)):
            for k in range(s.size):
                out[m + j, k] = out[j, k] * factor[k]
        m *= 2
    return out


def re_matmul(g: Complex, a: Complex) -> Real:
    """``Re(g @ a.T)`` for g (T, K) and a (C, K), as one real product: (T, C)."""
    g = np.ascontiguousarray(g)
    b = np.empty((2 * a.shape[1], a.shape[0]))
    b[0::2], b[1::2] = a.real.T, -a.imag.T
    return g.view(np.float64) @ b


def concat(*parts: ExpSum) -> ExpSum:
    """Stack channels of several sums into one sum over the union of their terms."""
    s = np.concatenate([p.s for p in parts])
    q = np.concatenate([p.q for p in parts])
    rows = sum(p.channels for p in parts)
    a = np.zeros((rows, s.size), complex)
    r = c = 0
    for p in parts:
        a[r : r + p.channels, c : c + p.s.size] = p.a
        r += p.channels
        c += p.s.size
    return ExpSum(s, q, a).merged()


@dataclass(frozen=True)
class Eigen:
    """Eigen-decomposition ``F = V diag(lam) V^-1`` of a real state matrix.

    Complex eigenvalues come in conjugate pairs with conjugate eigenvectors (as LAPACK returns
    them for a real matrix, or as built in closed form).
    """

    lam: Complex
    V: Complex
    Vinv: Complex

    @staticmethod
    def of(F: Real) -> Eigen:
        """Numerical decomposition of a diagonalisable real matrix `F`.

        Raises `DefectiveError` when F is (nearly) defective, e.g. a critically damped oscillator.
        """
        lam, V = np.linalg.eig(F)
        V = V.astype(complex)
        try:
            Vinv = np.linalg.inv(V)
        except np.linalg.LinAlgError:
            Vinv = np.full_like(V, np.inf)
        # 1-norm condition number: within a factor n of the 2-norm one, without an SVD
        cond = float(np.abs(V).sum(axis=0).max() * np.abs(Vinv).sum(axis=0).max())
        if not np.isfinite(cond) or cond > MAX_CONDITION:
            raise DefectiveError(
                f"a state matrix has (nearly) repeated modes (eigenvector condition {cond:.3g}),"
                " e.g. a critically damped subsystem; the closed form needs distinct modes"
            )
        return Eigen(lam.astype(complex), V, Vinv)


class DefectiveError(SolverError):
    """A state matrix without a well-conditioned eigen-decomposition."""


def respond(eig: Eigen, u: ExpSum, z0: Real, length: float) -> ExpSum:
    """State history of ``z' = F z + u(t)``, ``z(0) = z0`` on ``[0, length]``, exactly.

    Parameters
    ----------
    eig : Eigen
        Decomposition of F (n x n).
    u : ExpSum
        Input, n channels (the forcing of each state equation).
    z0 : ndarray of float, shape (n,)
        (n,) real initial state.
    length : float
        Segment length, s; sets which exponent-pole pairs count as resonant.

    Returns
    -------
    The state as an `ExpSum` of n channels. An exponent meeting a pole yields
    ``t**(q+1) exp(lambda t)`` terms, the analytic limit, never a division by zero.
    """
    n = eig.lam.size
    if not u.q.any():  # the usual case, compiled; None when an exponent meets a pole
        cont = np.ascontiguousarray  # (the kernel takes C-ordered arrays)
        a = _plain_response(
            cont(eig.V), cont(eig.Vinv), cont(eig.lam), cont(u.s), cont(u.a), cont(z0, float),
            float(length),
        )  # fmt: skip
        if a is not None:
            keep = eig.lam.imag >= 0
            s = np.concatenate([u.s, eig.lam[keep]])
            return ExpSum(s, np.zeros(s.size, np.int64), a).merged()
    else:  # powers of t in the input (an imported model's cubics), compiled
        cont = np.ascontiguousarray
        a = _powered_response(
            cont(eig.V), cont(eig.Vinv), cont(eig.lam), cont(u.s), cont(u.q), cont(u.a),
            cont(z0, float), float(length),
        )  # fmt: skip
        if a is not None:
            keep = eig.lam.imag >= 0
            top = np.repeat(u.q, u.q + 1)
            first = np.repeat(np.cumsum(u.q + 1) - (u.q + 1), u.q + 1)
            degree = top - (np.arange(top.size) - first)  # each input's degrees, highest first
            s = np.concatenate([np.repeat(u.s, u.q + 1), eig.lam[keep]])
            q = np.concatenate([degree, np.zeros(int(keep.sum()), np.int64)])
            return ExpSum(s, q, a).merged()
    f = eig.Vinv @ u.a  # modal forcing, (J, K)
    delta = u.s[None, :] - eig.lam[:, None]
    small = np.abs(delta) * max(length, 1e-300) < RESONANCE
    resonant = small & (f != 0)
    plain = ~small & (f != 0)
    # where a pair is not plain its particular coefficient is zero; the safe divisor avoids 0/0
    safe = np.where(plain, delta, 1.0)
    s_out: list[Complex] = []
    q_out: list[Int] = []
    a_out: list[Complex] = []  # state coefficients (n, k) blocks
    wp0 = np.zeros(n, complex)  # particular solution of the modal coordinates at t = 0

    deg0 = u.q == 0
    if deg0.any():
        c = np.where(plain[:, deg0], f[:, deg0] / safe[:, deg0], 0)
        wp0 += c.sum(axis=1)
        s_out.append(u.s[deg0])
        q_out.append(u.q[deg0])
        a_out.append(eig.V @ c)
    for k in np.flatnonzero(~deg0):
        deg = int(u.q[k])
        ck = np.where(plain[:, k], f[:, k] / safe[:, k], 0)
        for p in range(deg, -1, -1):
            if p < deg:
                ck = -(p + 1) * ck / safe[:, k]
            s_out.append(u.s[k : k + 1])
            q_out.append(np.array([p]))
            a_out.append((eig.V @ ck)[:, None])
        wp0 += ck
    for j, k in zip(*np.nonzero(resonant), strict=True):
        deg = int(u.q[k])
        for m in range(_SERIES_TERMS):
            p = deg + m + 1
            coef = f[j, k] * delta[j, k] ** m / (_factorial(m) * p)
            s_out.append(eig.lam[j : j + 1])
            q_out.append(np.array([p]))
            a_out.append(eig.V[:, j : j + 1] * coef)

    h = eig.Vinv @ (np.asarray(z0, float) - (eig.V @ wp0).real)
    keep = eig.lam.imag >= 0
    fold = np.where(eig.lam.imag > 0, 2.0, 1.0)[keep]
    s_out.append(eig.lam[keep])
    q_out.append(np.zeros(int(keep.sum()), np.int64))
    a_out.append(eig.V[:, keep] * (h[keep] * fold))
    return ExpSum(
        np.concatenate(s_out), np.concatenate(q_out).astype(np.int64), np.concatenate(a_out, axis=1)
    ).merged()


@numba.njit(
    "optional(c16[:, ::1])(c16[:, ::1], c16[:, ::1], c16[::1], c16[::1], c16[:, ::1], f8[::1], f8)",
    cache=True,
)
def _plain_response(
    V: Complex, Vinv: Complex, lam: Complex, s: Complex, a: Complex, z0: Real, length: float
) -> Complex | None:  # pragma: no cover - compiled; run by every closed-form segment
    """`respond`'s coefficients for inputs without powers: the particular response of each
    input term, then the homogeneous one of each pole with ``Im lam >= 0`` (doubled when
    complex); None when an exponent meets a pole (the resonant series)."""
    f = Vinv @ a  # modal forcing, (J, K)
    J, K = f.shape
    c = np.zeros((J, K), np.complex128)
    for j in range(J):
        for k in range(K):
            if f[j, k] != 0:
                delta = s[k] - lam[j]
                if abs(delta) * max(length, 1e-300) < RESONANCE:
                    return None
                c[j, k] = f[j, k] / delta
    h = Vinv @ (z0 - (V @ c.sum(axis=1)).real).astype(np.complex128)
    keep = np.flatnonzero(lam.imag >= 0)
    out = np.empty((V.shape[0], K + keep.size), np.complex128)
    out[:, :K] = V @ c
    for i in range(keep.size):
        j = keep[i]
        out[:, K + i] = V[:, j] * (h[j] * (2.0 if lam[j].imag > 0 else 1.0))
    return out


@numba.njit(
    "optional(c16[:, ::1])(c16[:, ::1], c16[:, ::1], c16[::1], c16[::1], i8[::1], c16[:, ::1],"
    " f8[::1], f8)",
    cache=True,
)
def _powered_response(
    V: Complex, Vinv: Complex, lam: Complex, s: Complex, q: Int, a: Complex, z0: Real, length: float
) -> Complex | None:  # pragma: no cover - compiled; run by every segment of an imported model
    """`respond`'s coefficients for inputs ``a t**q exp(s t)``: per input term its particular
    response's degrees ``q..0`` (``c_{p-1} = -p c_p / (s - lam)``), then the homogeneous
    terms as in `_plain_response`; None when an exponent meets a pole."""
    f = Vinv @ a  # modal forcing, (J, K)
    J, K = f.shape
    width = 0
    for k in range(K):
        width += q[k] + 1
    keep = np.flatnonzero(lam.imag >= 0)
    out = np.empty((V.shape[0], width + keep.size), np.complex128)
    wp0 = np.zeros(J, np.complex128)
    ck = np.empty(J, np.complex128)
    col = 0
    for k in range(K):
        for j in range(J):
            ck[j] = 0.0
            if f[j, k] != 0:
                delta = s[k] - lam[j]
                if abs(delta) * max(length, 1e-300) < RESONANCE:
                    return None
                ck[j] = f[j, k] / delta
        for p in range(q[k], -1, -1):
            if p < q[k]:
                for j in range(J):
                    ck[j] = -(p + 1) * ck[j] / (s[k] - lam[j])
            out[:, col] = V @ ck
            col += 1
        wp0 += ck
    h = Vinv @ (z0 - (V @ wp0).real).astype(np.complex128)
    for i in range(keep.size):
        j = keep[i]
        out[:, width + i] = V[:, j] * (h[j] * (2.0 if lam[j].imag > 0 else 1.0))
    return out


def _factorial(m: int) -> float:
    out = 1.0
    for i in range(2, m + 1):
        out *= i
    return out
