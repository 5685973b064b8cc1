"""The beam's modes: the one home of mode shapes and natural frequencies.

A uniform Euler-Bernoulli beam of `length` ``L`` over spans ``l_1, l_2, ...`` (pinned
intermediate supports), each end pinned, clamped or free. On span ``p = [a, b]`` every mode is

    phi(x) = A cos(beta (x - a)) + B sin(beta (x - a)) + C exp(-beta (x - a)) + D exp(-beta (b - x))

with one wavenumber ``beta`` for the whole beam (``beta^4 = omega^2 rho A / (E I)``). The
decaying exponentials stand in for cosh and sinh: every term is at most 1 in magnitude on its
span, so high modes keep full precision. The wavenumbers are the roots of the determinant of the
end and support conditions (`conditions`), bracketed on a fine grid and refined by Brent's
method to machine precision. Shapes are scaled to ``integral phi^2 dx = L / 2``, so every mode's
modal mass is ``rho A L / 2`` as for ``sin(m pi x / L)``; a single pinned-pinned span keeps
exactly those sines (`Modes.sines`).

Under a load at constant speed ``v`` each term is an exponential in time, so the closed form
stays exact (`Modes.along`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from solver.errors import SolverError

Real = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: Largest ``beta h`` (a mode's wavenumber times its span) the closed form takes: each span's
#: growing exponential ``exp(beta v t)`` must stay a finite float over the span's crossing.
MAX_REACH = 700.0
#: Largest smallest-to-largest singular value ratio of the conditions at a root.
_NULL = 1e-8
#: Grid points per mean spacing of the wavenumbers ``pi / L`` when bracketing the roots.
_BRACKETS = 16


@dataclass(frozen=True)
class Modes:
    """Natural frequencies and shapes of a beam's first modes.

    Parameters
    ----------
    omega : ndarray, shape (n,)
        Natural circular frequencies, rad/s, ascending.
    beta : ndarray, shape (n,)
        Wavenumbers, 1/m.
    edges : ndarray, shape (P + 1,)
        Span ends from 0 to L, m.
    coef : ndarray, shape (P, n, 4)
        ``A, B, C, D`` of each mode on each span (see the module's docstring).
    sines : bool
        Whether the shapes are ``sin(m pi x / L)`` (one pinned-pinned span).
    """

    omega: Real
    beta: Real
    edges: Real
    coef: Real
    sines: bool

    @property
    def count(self) -> int:
        """Number of modes."""
        return int(self.omega.size)

    @property
    def breaks(self) -> Real:
        """Intermediate supports, m: where a shape's expression changes."""
        return self.edges[1:-1]

    def span(self, x: float | Real) -> NDArray[np.int64]:
        """Index of the span holding `x` (m); at a support, the span ahead of it."""
        return np.searchsorted(self.breaks, np.asarray(x, dtype=float), side="right")

    def derivative(self, x: float | Real, order: int = 0) -> Real:
        """``d^k phi_m / dx^k`` at `x` (m) for ``k = order`` (1/m^k): shape (n,) for a scalar
        `x`, else (n, len(x))."""
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        turn = 0.5 * np.pi * order
        scale = self.beta[:, None] ** order
        if self.sines:
            out = scale * np.sin(np.multiply.outer(self.beta, xs) + turn)
        else:
            out = np.empty((self.count, xs.size))
            p = self.span(xs)
            for k in p[:1] if xs.size == 1 else np.unique(p):
                at = p == k
                a, b = self.edges[k], self.edges[k + 1]
                bx = np.multiply.outer(self.beta, xs[at] - a) + turn
                A, B, C, D = (self.coef[k, :, i, None] for i in range(4))
                e1 = np.exp(-np.multiply.outer(self.beta, xs[at] - a))
                e2 = np.exp(-np.multiply.outer(self.beta, b - xs[at]))
                out[:, at] = scale * (
                    A * np.cos(bx) + B * np.sin(bx) + (-1) ** order * C * e1 + D * e2
                )
        return out[:, 0] if np.ndim(x) == 0 else out

    def jet(self, x: Real) -> tuple[Real, Real, Real]:
        """``phi_m``, ``phi_m'`` (1/m) and ``phi_m''`` (1/m^2) at points `x` (m, shape (T,)),
        each (n, T): the trigonometric and exponential factors computed once for the three."""
        xs = np.asarray(x, dtype=float)
        b = self.beta[:, None]
        if self.sines:
            bx = np.multiply.outer(self.beta, xs)
            s, c = np.sin(bx), np.cos(bx)
            return s, b * c, -(b * b) * s
        phi, dphi, ddphi = (np.empty((self.count, xs.size)) for _ in range(3))
        p = self.span(xs)
        for k in p[:1] if xs.size == 1 else np.unique(p):
            at = p == k
            u = np.multiply.outer(self.beta, xs[at] - self.edges[k])
            c, s = np.cos(u), np.sin(u)
            e1 = np.exp(-u)
            e2 = np.exp(-np.multiply.outer(self.beta, self.edges[k + 1] - xs[at]))
            A, B, C, D = (self.coef[k, :, i, None] for i in range(4))
            ce, de = C * e1, D * e2
            phi[:, at] = A * c + B * s + ce + de
            dphi[:, at] = b * (B * c - A * s - ce + de)
            ddphi[:, at] = b * b * (ce + de - A * c - B * s)
        return phi, dphi, ddphi

    def shapes(self, x: float | Real) -> Real:
        """``phi_m(x)`` at `x` (m), shape (n,) for a scalar `x`, else (n, len(x))."""
        if self.sines:  # (the v1 beam's path, kept as short as it was)
            return np.sin(np.multiply.outer(self.beta, x))
        return self.derivative(x, 0)

    def slopes(self, x: float | Real) -> Real:
        """``phi_m'(x)``, 1/m, shaped as `shapes`."""
        return self.derivative(x, 1)

    def curvatures(self, x: float | Real) -> Real:
        """``phi_m''(x)``, 1/m^2, shaped as `shapes`."""
        return self.derivative(x, 2)

    def along(
        self, x0: float, v: float, span: int | None = None
    ) -> tuple[Complex, Complex, NDArray[np.int64]]:
        """``phi_m(x0 + v t)`` from `x0` (m) at speed `v` (m/s) on `span` (default: the span
        ahead of `x0`), as ``Re sum_k a[k] exp(s[k] t)``: exponents `s` (1/s), coefficients
        `a` and the mode of each term; one term per mode for sines, three otherwise."""
        n = self.count
        modes = np.arange(n)
        if self.sines:
            return 1j * self.beta * v, -1j * np.exp(1j * self.beta * x0), modes
        p = int(self.span(x0)) if span is None else span
        a, b = self.edges[p], self.edges[p + 1]
        reach = float(self.beta[-1] * (b - a))
        if reach > MAX_REACH:  # exp(beta v t) would overflow before its tiny factor rescues it
            most = int(np.searchsorted(self.beta * (b - a), MAX_REACH))
            raise SolverError(
                f"`modes`: {self.count} modes on a span of {b - a:.6g} m reach beta h = "
                f"{reach:.4g}, beyond the closed form's {MAX_REACH:g} on beams other than "
                f"one pinned span; use at most {most} modes"
            )
        A, B, C, D = self.coef[p].T
        s = np.concatenate([1j * self.beta * v, -self.beta * v, self.beta * v]).astype(complex)
        coef = np.concatenate(
            [
                (A - 1j * B) * np.exp(1j * self.beta * (x0 - a)),
                C * np.exp(-self.beta * (x0 - a)),
                D * np.exp(-self.beta * (b - x0)),
            ]
        ).astype(complex)
        keep = coef != 0
        return s[keep], coef[keep], np.tile(modes, 3)[keep]


def _ends(bh: Real) -> tuple[Real, Real]:
    """Rows of value, slope / beta, moment / beta^2 and shear / beta^3 (as multiples of
    ``A, B, C, D``) at a span's left end and at its right end, for ``beta h`` of shape (G,):
    (G, 4, 4) each."""
    c, s, e = np.cos(bh), np.sin(bh), np.exp(-bh)
    one, zero = np.ones_like(bh), np.zeros_like(bh)
    left = [[one, zero, one, e], [zero, one, -one, e], [-one, zero, one, e], [zero, -one, -one, e]]
    right = [[c, s, e, one], [-s, c, -e, one], [-c, -s, e, one], [s, -c, -e, one]]
    return np.moveaxis(np.array(left), -1, 0), np.moveaxis(np.array(right), -1, 0)


#: Which of value, slope, moment, shear an end condition sets to zero.
_END_ROWS = {"pinned": [0, 2], "clamped": [0, 1], "free": [2, 3]}


def conditions(beta: Real, spans: tuple[float, ...], supports: tuple[str, str]) -> Real:
    """Matrices of the end and support conditions on the ``4 P`` coefficients at wavenumbers
    `beta` (1/m, shape (G,)): shape (G, 4 P, 4 P).

    Their determinants vanish at the beam's wavenumbers; a null vector holds the shape.
    """
    P = len(spans)
    beta = np.atleast_1d(np.asarray(beta, dtype=float))
    M = np.zeros((beta.size, 4 * P, 4 * P))
    ends = [_ends(beta * h) for h in spans]
    M[:, 0:2, 0:4] = ends[0][0][:, _END_ROWS[supports[0]]]
    r = 2
    for p in range(P - 1):
        right, left = ends[p][1], ends[p + 1][0]
        cl, cr = slice(4 * p, 4 * p + 4), slice(4 * p + 4, 4 * p + 8)
        M[:, r, cl] = right[:, 0]  # no deflection at the support, on either side
        M[:, r + 1, cr] = left[:, 0]
        M[:, r + 2, cl], M[:, r + 2, cr] = right[:, 1], -left[:, 1]  # continuous slope
        M[:, r + 3, cl], M[:, r + 3, cr] = right[:, 2], -left[:, 2]  # continuous moment
        r += 4
    M[:, r : r + 2, 4 * P - 4 :] = ends[-1][1][:, _END_ROWS[supports[1]]]
    return M


def unstable(spans: int, supports: tuple[str, str]) -> bool:
    """Whether `supports` at the ends of `spans` continuous spans leave a rigid-body motion
    (a mechanism): no clamped end and fewer than two supported points."""
    if "clamped" in supports:
        return False
    points = spans - 1 + sum(s == "pinned" for s in supports)
    return points < 2


def beam_modes(
    n: int,
    spans: tuple[float, ...],
    supports: tuple[str, str],
    stiffness_per_mass: float,
) -> Modes:
    """The first `n` modes of a uniform beam (cached).

    Parameters
    ----------
    n : int
        Number of modes.
    spans : tuple of float
        Span lengths, m.
    supports : (str, str)
        Left and right end: "pinned", "clamped" or "free".
    stiffness_per_mass : float
        ``E I / (rho A)``, m^4/s^2.
    """
    ends = (str(supports[0]), str(supports[1]))
    return _modes(int(n), tuple(float(h) for h in spans), ends, float(stiffness_per_mass))


@lru_cache(maxsize=64)
def _modes(n: int, spans: tuple[float, ...], supports: tuple[str, str], ratio: float) -> Modes:
    if unstable(len(spans), supports):
        raise SolverError(f"supports {list(supports)} over {len(spans)} span(s) are a mechanism")
    length = sum(spans)
    edges = np.concatenate([[0.0], np.cumsum(spans)])
    edges[-1] = length
    if len(spans) == 1 and supports == ("pinned", "pinned"):  # `Beam.simply_supported`
        beta: Real = np.arange(1, n + 1, dtype=float) * (np.pi / length)
        coef = np.zeros((1, n, 4))
        coef[0, :, 1] = 1.0
        return Modes(beta**2 * np.sqrt(ratio), beta, edges, coef, True)
    beta = _wavenumbers(n, spans, supports)
    sv = np.linalg.svd(conditions(beta, spans, supports), compute_uv=False)
    worst = float((sv[:, -1] / sv[:, 0]).max())
    if worst > _NULL:  # a sign change of rounding, not a root: never return a wrong mode
        raise SolverError(
            f"the modes of spans {list(spans)} with ends {list(supports)} are singular to "
            f"rounding (conditions {worst:.3g} from singular at a root)"
        )
    coef = _shapes(beta, spans, supports)
    return Modes(beta**2 * np.sqrt(ratio), beta, edges, coef, False)


def _det(beta: Real, spans: tuple[float, ...], supports: tuple[str, str]) -> Real:
    return np.asarray(np.linalg.det(conditions(beta, spans, supports)))


def _wavenumbers(n: int, spans: tuple[float, ...], supports: tuple[str, str]) -> Real:
    """The first `n` roots of the conditions' determinant, 1/m.

    Sign changes on a grid of `_BRACKETS` points per ``pi / L`` bracket the roots; where the
    determinant dips towards zero between two grid points without changing sign, the bottom
    of the dip (Brent's bounded search) splits a close pair of roots (nearly equal spans give
    such clusters). Every bracket is then bisected at once down to the last bit.
    """
    step = np.pi / (sum(spans) * _BRACKETS)
    brackets: list[tuple[float, float]] = []
    start = 1e-3 * step
    while len(brackets) < n:
        grid = start + step * np.arange(_BRACKETS * (n - len(brackets) + 2) + 1)
        d = _det(grid, spans, supports)
        for i in range(grid.size - 1):
            if d[i] == 0.0 or d[i] * d[i + 1] < 0.0:
                brackets.append((float(grid[i]), float(grid[i + 1])))
            elif 0 < i and min(d[i - 1] * d[i], d[i] * d[i + 1]) > 0.0:
                if abs(d[i]) < min(abs(d[i - 1]), abs(d[i + 1])):
                    brackets += _split(grid[i - 1], grid[i + 1], np.sign(d[i]), spans, supports)
        start = float(grid[-1])
    brackets = sorted(set(brackets))[:n]
    a, b = np.array(brackets).T
    fa = np.sign(_det(a, spans, supports))
    for _ in range(128):
        mid = 0.5 * (a + b)
        if not np.any((mid > a) & (mid < b)):
            break
        fm = np.sign(_det(mid, spans, supports))
        left = fm * fa > 0.0
        a = np.where(left, mid, a)
        b = np.where(left, b, mid)
        fa = np.where(left, fm, fa)
    return 0.5 * (a + b)


def _split(
    lo: float, hi: float, sign: float, spans: tuple[float, ...], supports: tuple[str, str]
) -> list[tuple[float, float]]:
    """Brackets of the two roots in a dip of the determinant on ``[lo, hi]`` towards zero from
    `sign`, or none when its bottom keeps the sign."""
    res = minimize_scalar(
        lambda x: sign * float(_det(np.array([x]), spans, supports)[0]),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-15 * hi},
    )
    if res.fun >= 0.0:
        return []
    return [(lo, float(res.x)), (float(res.x), hi)]


def _shapes(beta: Real, spans: tuple[float, ...], supports: tuple[str, str]) -> Real:
    """Coefficients (P, n, 4) of the modes at wavenumbers `beta` (n,), scaled to
    ``integral phi^2 = L / 2`` (Gauss-Legendre, 12 points per radian pair of the highest
    mode) and signed so that each mode's first lobe from the left end is positive."""
    _, _, vt = np.linalg.svd(conditions(beta, spans, supports))
    coef = vt[:, -1].reshape(beta.size, len(spans), 4).transpose(1, 0, 2)
    nodes, weights = np.polynomial.legendre.leggauss(12)
    square = np.zeros(beta.size)
    first = np.zeros(beta.size)
    for p, h in enumerate(spans):
        panels = int(np.ceil(beta.max() * h / 2.0)) + 1
        width = h / panels
        x = (width * (np.arange(panels)[:, None] + 0.5 * (nodes + 1.0))).ravel()
        w = np.tile(0.5 * width * weights, panels)
        bx = np.multiply.outer(beta, x)
        A, B, C, D = (coef[p, :, k, None] for k in range(4))
        tail = np.exp(-np.multiply.outer(beta, h - x))
        phi = A * np.cos(bx) + B * np.sin(bx) + C * np.exp(-bx) + D * tail
        square += phi**2 @ w
        big = np.abs(phi) > 1e-3 * np.abs(phi).max(axis=1, keepdims=True)
        lobe = phi[np.arange(beta.size), big.argmax(axis=1)]
        first = np.where(first == 0.0, lobe, first)
    scale = np.sqrt(0.5 * sum(spans) / square) * np.where(first >= 0.0, 1.0, -1.0)
    return coef * scale[None, :, None]
