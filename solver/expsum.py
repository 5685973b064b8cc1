"""Exponential sums: the closed-form representation of every history on a segment.

A real signal on a segment's local time ``t in [0, L]`` is stored as

    x_c(t) = Re sum_k a[c, k] t**q[k] exp(s[k] t)

for channels ``c``. Only one of each complex-conjugate pair of terms is kept: a real linear
system maps ``Re u`` to ``Re`` of its response to ``u``, so the representation stays closed under
the operations used here (linear response, derivative, products with sinusoids).
Polynomial factors ``t**q`` appear where an exponent meets a pole (resonance: the analytic
limit of the response) and where an imported model's cubic shapes are crossed.

Consecutive segments of one system whose inputs share their terms (a run, see
`solver.closed_form.Run`) are held as one sum with stacked coefficients ``a[i, c, k]``, one
row block per segment: every operation but evaluation acts on them all at once.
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
    a : ndarray of complex, shape (C, K) or (S, C, K)
        Coefficients in the channel's unit; (S, C, K) for S segments of a run sharing the
        terms (evaluated one at a time, by `take`).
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
        return int(self.a.shape[-2])

    def take(self, i: int) -> ExpSum:
        """Segment i of a run's stacked sum (a sum shared by every segment: itself)."""
        return self if self.a.ndim == 2 else ExpSum(self.s, self.q, self.a[i])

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
            np.concatenate([self.a * self.s, self.a[..., lower] * self.q[lower]], axis=-1),
        ).merged()

    def project(self, weights: NDArray[np.floating] | NDArray[np.complexfloating]) -> ExpSum:
        """Linear combinations of channels: ``weights @ channels``, weights of shape (C', C)."""
        return ExpSum(self.s, self.q, np.asarray(weights) @ self.a)

    def merged(self) -> ExpSum:
        """The same signal with equal ``(s, q)`` terms summed."""
        if self.s.size < 2:
            return self
        s, q, inverse = union(self.s, self.q)
        if s.size == self.s.size:
            return self
        return ExpSum(s, q, self.a @ _summing(inverse, s.size))


def union(s: Complex, q: Int) -> tuple[Complex, Int, Int]:
    """The distinct terms ``(s, q)`` (sorted) and, per given term, the index of its own."""
    # complex values sort by real then imaginary part
    order = np.lexsort((q, s.imag, s.real)) if q.any() else s.argsort()
    ss, qq = s[order], q[order]
    new = np.empty(s.size, bool)
    new[:1] = True
    np.not_equal(ss[1:], ss[:-1], out=new[1:])
    new[1:] |= qq[1:] != qq[:-1]
    inverse = np.empty(s.size, np.int64)
    inverse[order] = np.cumsum(new) - 1
    return ss[new], qq[new], inverse


def _summing(inverse: Int, size: int) -> Real:
    """The 0/1 matrix (K, size) summing term k into column ``inverse[k]`` (``a @`` it)."""
    into = np.zeros((inverse.size, size))
    into[np.arange(inverse.size), inverse] = 1.0
    return into


def exp_grid(s: Complex, step: float, n: int) -> Complex:
    """``exp(s t_j)`` on ``t_j = j * step``, j < n, for exponents `s` (K,): shape (n, K).

    Built by doubling, ``exp(s t_(j + m)) = exp(s t_j) exp(s m step)`` for m = 1, 2, 4, ...:
    about log2(n) complex exponentials per exponent instead of n (a complex exponential costs
    twenty products), and each value carries at most log2(n) + 1 roundings. Factors below
    ``exp(-350)`` are flushed to 0: a product of two such factors stays a normal number
    (subnormal operands slow floating-point arithmetic a hundredfold). Compiled (numba).
    """
    return compiled_exp_grid(np.ascontiguousarray(s, complex), float(step), int(n))


@numba.njit("c16[:, ::1](c16[::1], f8, i8)", cache=True)
def compiled_exp_grid(s: Complex, step: float, n: int) -> Complex:  # pragma: no cover - compiled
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


@numba.njit("f8[::1](c16[::1], i8[::1], f8)", cache=True)
def reach(s: Complex, q: Int, length: float) -> Real:  # pragma: no cover - compiled
    """Per term, a bound of ``|t**q exp(s t)|`` on ``[0, length]`` (s): ``max(length, 1)**q
    exp(max(Re s, 0) length)``. A growing term (a hyperbolic part of a mode shape under a
    moving load, ``exp(beta v t)``) is small where a segment starts and large where it ends:
    its coefficient alone says nothing of its size. Finite: the closed form keeps every
    ``Re s * length`` within `solver.modes.MAX_REACH` (it refuses more modes). Compiled (numba)."""
    out = np.empty(s.size)
    for k in range(s.size):
        out[k] = max(length, 1.0) ** q[k] * np.exp(max(s[k].real, 0.0) * length)
    return out


def re_matmul(g: Complex, a: Complex) -> Real:
    """``Re(g @ a.T)`` for g (T, K) and a (C, K), as one real product: (T, C)."""
    g = np.ascontiguousarray(g)
    b = np.empty((2 * a.shape[1], a.shape[0]))
    b[0::2], b[1::2] = a.real.T, -a.imag.T
    return g.view(np.float64) @ b


def concat(*parts: ExpSum) -> ExpSum:
    """Stack channels of several sums into one sum over the union of their terms (a run's
    stacked sums and single ones alike: the latter hold on every segment)."""
    s, q, inverse = union(*(np.concatenate([getattr(p, n) for p in parts]) for n in "sq"))
    rows = sum(p.channels for p in parts)
    stack = np.broadcast_shapes(*(p.a.shape[:-2] for p in parts))
    a = np.zeros((*stack, rows, s.size), complex)
    r = c = 0
    for p in parts:
        cols = inverse[c : c + p.s.size]
        if (np.diff(np.sort(cols)) > 0).all():  # a merged part: each term its own column
            a[..., r : r + p.channels, cols] = p.a
        else:  # terms repeated within the part
            a[..., r : r + p.channels, :] = p.a @ _summing(cols, s.size)
        r += p.channels
        c += p.s.size
    return ExpSum(s, q, a)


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


def _resonant(eig: Eigen, u: ExpSum, z0: Real, length: float) -> ExpSum:
    """State history of ``z' = F z + u(t)``, ``z(0) = z0`` on ``[0, length]`` (s) where an
    input exponent meets a pole: ``t**(q+1) exp(lambda t)`` terms, the analytic limit
    (`RESONANCE`), never a division by zero. `u` has n channels, `z0` is real (n,)."""
    n = eig.lam.size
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


def _terms(eig: Eigen, u: ExpSum) -> tuple[Complex, Int, Int]:
    """Exponents and degrees of the compiled responses' columns, each distinct: the input
    terms' and their lower degrees, then the poles with ``Im lam >= 0``; and the column of each
    input term's degrees from its own down to 0, in that order."""
    keep = eig.lam.imag >= 0
    poles = eig.lam[keep]
    if not u.q.any():
        s = np.concatenate([u.s, poles])
        return s, np.zeros(s.size, np.int64), np.arange(u.s.size)
    top = np.repeat(u.q, u.q + 1)
    first = np.repeat(np.cumsum(u.q + 1) - (u.q + 1), u.q + 1)
    degree = top - (np.arange(top.size) - first)  # each input's degrees, highest first
    s, q, cols = union(np.repeat(u.s, u.q + 1), degree)
    return np.concatenate([s, poles]), np.concatenate([q, np.zeros(poles.size, np.int64)]), cols


class ResonanceError(SolverError):
    """An input term of a run's segment meets a pole: the run is solved segment by segment."""


def respond_run(eig: Eigen, u: ExpSum, z0: Real, lengths: Real) -> tuple[ExpSum, Real]:
    """State histories of ``z' = F z + u(t)`` on each segment of a run in turn, exactly,
    each from the state the one before ends in.

    Parameters
    ----------
    eig : Eigen
        Decomposition of F (n x n), the same on every segment.
    u : ExpSum
        Input, n channels (the forcing of each state equation), coefficients stacked per
        segment (S, n, K) or shared (n, K).
    z0 : ndarray of float, shape (n,)
        The real state at the run's start.
    lengths : ndarray of float, shape (S,)
        Segment lengths, s; they set which exponent-pole pairs count as resonant.

    Returns
    -------
    The stacked state histories (S, n, W) and the state at each segment's end (S, n).
    A single segment where an input exponent meets a pole takes the analytic limit
    (``t**(q+1) exp(lambda t)`` terms); on a run of several, `ResonanceError` is raised.
    """
    S = lengths.size
    cont = np.ascontiguousarray  # (the kernel takes C-ordered arrays)
    s, q, cols = _terms(eig, u)
    a = cont(u.a) if u.a.ndim == 3 else np.repeat(u.a[None], S, axis=0)
    ok, out, ends = _run_response(
        cont(eig.V), cont(eig.Vinv), cont(eig.lam), cont(u.s), cont(u.q), a, cont(z0, float),
        cont(lengths, float), s, q, cols,
    )  # fmt: skip
    if ok:
        return ExpSum(s, q, out), ends
    if S > 1:
        raise ResonanceError("an input term meets a pole on a segment of the run")
    x = _resonant(eig, u.take(0), z0, float(lengths[0]))
    return ExpSum(x.s, x.q, x.a[None]), x(lengths).T


@numba.njit(cache=True)
def _sparse(M: Complex) -> tuple[Int, Int, Complex]:  # pragma: no cover - compiled
    """`M`'s nonzeros by rows: row pointers, columns and values (compressed sparse rows)."""
    n, m = M.shape
    ptr = np.zeros(n + 1, np.int64)
    for r in range(n):
        for c in range(m):
            if M[r, c] != 0:
                ptr[r + 1] += 1
    ptr = np.cumsum(ptr)
    idx = np.empty(ptr[-1], np.int64)
    val = np.empty(ptr[-1], np.complex128)
    i = 0
    for r in range(n):
        for c in range(m):
            if M[r, c] != 0:
                idx[i], val[i] = c, M[r, c]
                i += 1
    return ptr, idx, val


@numba.njit(cache=True)
def _times(
    M: Complex, sparse: bool, ptr: Int, idx: Int, val: Complex, B: Complex
) -> Complex:  # pragma: no cover - compiled
    """``M @ B``: through M's nonzeros (`_sparse`) when `sparse`, else as a dense product."""
    if not sparse:
        return M @ B
    out = np.zeros((M.shape[0], B.shape[1]), np.complex128)
    for r in range(M.shape[0]):
        for i in range(ptr[r], ptr[r + 1]):
            v, c = val[i], idx[i]
            for w in range(B.shape[1]):
                out[r, w] += v * B[c, w]
    return out


@numba.njit(
    "Tuple((b1, c16[:, :, ::1], f8[:, ::1]))(c16[:, ::1], c16[:, ::1], c16[::1], c16[::1],"
    " i8[::1], c16[:, :, ::1], f8[::1], f8[::1], c16[::1], i8[::1], i8[::1])",
    cache=True,
)
def _run_response(
    V: Complex,
    Vinv: Complex,
    lam: Complex,
    s: Complex,
    q: Int,
    a: Complex,
    z0: Real,
    lengths: Real,
    s_out: Complex,
    q_out: Int,
    cols: Int,
) -> tuple[bool, Complex, Real]:  # pragma: no cover - compiled; run by every run of segments
    """`respond_run`'s segments in turn; False when an exponent meets a pole.

    In modal coordinates ``w = V^-1 z`` each input term ``f t**p exp(s t)`` of mode j has the
    particular response of degrees ``p..0``, ``c_p = f / (s - lam_j)``, ``c_(r-1) = -r c_r /
    (s - lam_j)``, summed into the columns `cols` of the output terms `s_out`, `q_out`
    (`_terms`); the homogeneous response of each pole with ``Im lam >= 0`` (doubled when
    complex) matches the start state. Products with V and V^-1 go through their nonzeros
    when they are sparse (uncoupled modes: 2 x 2 blocks).
    """
    S, n, W = a.shape[0], V.shape[0], s_out.size
    J, K = lam.size, s.size
    keep = np.flatnonzero(lam.imag >= 0)
    width = W - keep.size  # the particular responses' columns
    vp, vi, vv = _sparse(V)
    ip, ii, iv = _sparse(Vinv)
    sparse = vv.size + iv.size < n * n  # at most half the two matrices' entries are nonzero
    out = np.empty((S, n, W), np.complex128)
    ends = np.empty((S, n))
    z = np.empty((n, 1), np.complex128)
    z[:, 0] = z0
    modal = np.empty((J, width), np.complex128)
    wp0 = np.empty((J, 1), np.complex128)
    ck = np.empty(J, np.complex128)
    e = np.empty(W, np.complex128)
    inv = np.empty((J, K), np.complex128)  # 1 / (s_k - lam_j), the same on every segment
    gap = np.empty((J, K))
    for j in range(J):
        for k in range(K):
            delta = s[k] - lam[j]
            gap[j, k] = abs(delta)
            inv[j, k] = 1.0 / delta if delta != 0 else 0.0
    for i in range(S):
        f = _times(Vinv, sparse, ip, ii, iv, np.ascontiguousarray(a[i]))  # modal forcing (J, K)
        modal[:] = 0.0
        wp0[:] = 0.0
        col = 0
        for k in range(K):
            for j in range(J):
                ck[j] = 0.0
                if f[j, k] != 0:
                    if gap[j, k] * max(lengths[i], 1e-300) < RESONANCE:
                        return False, out, ends
                    ck[j] = f[j, k] * inv[j, k]
            for p in range(q[k], -1, -1):
                if p < q[k]:
                    for j in range(J):
                        ck[j] *= -(p + 1) * inv[j, k]
                for j in range(J):
                    modal[j, cols[col]] += ck[j]
                col += 1
            wp0[:, 0] += ck  # the particular response at t = 0: its degree-0 terms
        out[i, :, :width] = _times(V, sparse, vp, vi, vv, modal)
        rest = z - _times(V, sparse, vp, vi, vv, wp0).real
        h = _times(Vinv, sparse, ip, ii, iv, rest)[:, 0]
        for m in range(keep.size):
            j = keep[m]
            out[i, :, width + m] = V[:, j] * (h[j] * (2.0 if lam[j].imag > 0 else 1.0))
        for w in range(W):
            e[w] = np.exp(s_out[w] * lengths[i]) * lengths[i] ** q_out[w]
        for r in range(n):
            acc = 0.0
            for w in range(W):
                acc += (out[i, r, w] * e[w]).real
            ends[i, r] = acc
            z[r, 0] = acc
    return True, out, ends


def _factorial(m: int) -> float:
    out = 1.0
    for i in range(2, m + 1):
        out *= i
    return out
