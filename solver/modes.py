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

An imported modal model (`HermiteModes`, from a finite-element program) gives each mode's
values and slopes at stations; between them a shape is the cubic Hermite interpolant, so under
a load at constant speed it is a cubic polynomial in time on each element, and the closed form
stays exact for the interpolated model (each station is an event).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline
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
class ModeSet:
    """Natural frequencies, modal masses and damping, and shapes of a beam's first modes.

    Parameters
    ----------
    omega : ndarray, shape (n,)
        Natural circular frequencies, rad/s, ascending.
    mass : ndarray, shape (n,)
        Modal masses ``integral rho A phi^2 dx``, kg.
    zeta : ndarray, shape (n,)
        Modal damping ratios, -.
    edges : ndarray, shape (P + 1,)
        Ends of the pieces on which a shape has one expression, from 0 to L, m: the spans
        (`Modes`) or the elements between stations (`HermiteModes`).
    sines : bool
        Whether the shapes are ``sin(m pi x / L)`` (one pinned-pinned span).
    """

    omega: Real
    mass: Real
    zeta: Real
    edges: Real
    sines: bool
    _at: dict[float | tuple[float, ...], Real] = field(
        default_factory=dict, kw_only=True, compare=False, repr=False
    )

    def at(self, x: float | tuple[float, ...]) -> Real:
        """`shapes` at a fixed point or points (m), kept: the mounts, the midspan and the
        stations are asked for on every segment."""
        got = self._at.get(x)
        if got is None:
            got = self.shapes(x if isinstance(x, float) else np.array(x, dtype=float))
            if len(self._at) < 256:
                self._at[x] = got
        return got

    @property
    def count(self) -> int:
        """Number of modes."""
        return int(self.omega.size)

    @property
    def breaks(self) -> Real:
        """Interior piece ends, m: where a shape's expression changes (a load crossing one is
        an event of the closed form)."""
        return self.edges[1:-1]

    def span(self, x: float | Real) -> NDArray[np.int64]:
        """Index of the piece holding `x` (m); at a piece end, the piece ahead of it."""
        return np.searchsorted(self.breaks, np.asarray(x, dtype=float), side="right")

    def derivative(self, x: float | Real, order: int = 0) -> Real:
        """``d^k phi_m / dx^k`` at `x` (m) for ``k = order`` (1/m^k): shape (n,) for a scalar
        `x`, else (n, len(x))."""
        raise NotImplementedError

    def jet(self, x: Real) -> tuple[Real, Real, Real]:
        """``phi_m``, ``phi_m'`` (1/m) and ``phi_m''`` (1/m^2) at points `x` (m, shape (T,)),
        each (n, T)."""
        xs = np.asarray(x, dtype=float)
        return self.derivative(xs, 0), self.derivative(xs, 1), self.derivative(xs, 2)

    def shapes(self, x: float | Real) -> Real:
        """``phi_m(x)`` at `x` (m), shape (n,) for a scalar `x`, else (n, len(x))."""
        return self.derivative(x, 0)

    def slopes(self, x: float | Real) -> Real:
        """``phi_m'(x)``, 1/m, shaped as `shapes`."""
        return self.derivative(x, 1)

    def curvatures(self, x: float | Real) -> Real:
        """``phi_m''(x)``, 1/m^2, shaped as `shapes`."""
        return self.derivative(x, 2)

    @property
    def mean_square(self) -> Real:
        """``integral phi_m^2 dx / L`` per mode, -: over `mass`, the share of a load's mass
        the linear-inertia model adds to each mode's."""
        raise NotImplementedError

    def along(
        self, x0: Real, v: float, span: NDArray[np.int64]
    ) -> tuple[Complex, NDArray[np.int64], Complex, NDArray[np.int64]]:
        """``phi_m(x0_i + v t)`` from each start `x0` (m, shape (S,)) at speed `v` (m/s) on
        pieces `span` (S,), as ``Re sum_k a[i, k] t**q[k] exp(s[k] t)``: exponents `s` (1/s),
        degrees `q` and the mode of each term, the same on every piece, and coefficients `a`
        (S, K)."""
        raise NotImplementedError


@dataclass(frozen=True)
class Modes(ModeSet):
    """The analytic modes of a uniform beam (see the module's docstring).

    Parameters
    ----------
    beta : ndarray, shape (n,)
        Wavenumbers, 1/m.
    coef : ndarray, shape (P, n, 4)
        ``A, B, C, D`` of each mode on each span.
    """

    beta: Real
    coef: Real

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

    @property
    def mean_square(self) -> Real:
        """One half for every mode (the shapes' scaling)."""
        return np.full(self.count, 0.5)

    def along(
        self, x0: Real, v: float, span: NDArray[np.int64]
    ) -> tuple[Complex, NDArray[np.int64], Complex, NDArray[np.int64]]:
        """`ModeSet.along`: exponentials only (degrees 0); one term per mode for sines, three
        otherwise."""
        n = self.count
        modes = np.arange(n)
        x = np.asarray(x0, dtype=float)[:, None]
        if self.sines:
            zero = np.zeros(n, np.int64)
            return 1j * self.beta * v, zero, -1j * np.exp(1j * self.beta * x), modes
        span = np.asarray(span, np.int64)
        a, b = self.edges[span][:, None], self.edges[span + 1][:, None]  # (S, 1)
        widest = float((b - a).max())
        reach = float(self.beta[-1] * widest)
        if reach > MAX_REACH:  # exp(beta v t) would overflow before its tiny factor rescues it
            most = int(np.searchsorted(self.beta * widest, MAX_REACH))
            raise SolverError(
                f"`modes`: {self.count} modes on a span of {widest:.6g} m reach beta h = "
                f"{reach:.4g}, beyond the closed form's {MAX_REACH:g} on beams other than "
                f"one pinned span; use at most {most} modes"
            )
        A, B, C, D = np.moveaxis(self.coef[span], -1, 0)  # each (S, n)
        s = np.concatenate([1j * self.beta * v, -self.beta * v, self.beta * v]).astype(complex)
        coef = np.concatenate(
            [
                (A - 1j * B) * np.exp(1j * self.beta * (x - a)),
                C * np.exp(-self.beta * (x - a)),
                D * np.exp(-self.beta * (b - x)),
            ],
            axis=1,
        ).astype(complex)
        keep = (coef != 0).any(axis=0)  # a term no span has (exp never underflows)
        degree = np.zeros(int(keep.sum()), np.int64)
        return s[keep], degree, coef[:, keep], np.tile(modes, 3)[keep]


#: Gauss-Legendre rule exact for a squared cubic (degree 6) on each element.
_GAUSS = np.polynomial.legendre.leggauss(4)


@dataclass(frozen=True)
class HermiteModes(ModeSet):
    """An imported modal model: each shape given at stations (`edges`) with its slopes, the
    cubic Hermite interpolant between them.

    Parameters
    ----------
    poly : ndarray, shape (E, n, 4)
        ``phi_m = sum_k poly[e, m, k] u**k`` on element e, ``u = (x - x_e) / h_e`` in [0, 1].
    square : ndarray, shape (n,)
        ``integral phi_m^2 dx / L``, exact for the cubics.
    """

    poly: Real
    square: Real

    def derivative(self, x: float | Real, order: int = 0) -> Real:
        """`ModeSet.derivative` of the interpolant (its second derivative is piecewise linear,
        its third piecewise constant)."""
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        out = self._orders(xs, (order,))[0]
        return out[:, 0] if np.ndim(x) == 0 else out

    def jet(self, x: Real) -> tuple[Real, Real, Real]:
        """`ModeSet.jet`: the element's powers of ``u`` computed once for the three."""
        phi, dphi, ddphi = self._orders(np.asarray(x, dtype=float), (0, 1, 2))
        return phi, dphi, ddphi

    def _orders(self, xs: Real, orders: tuple[int, ...]) -> list[Real]:
        """Derivatives of the given orders at points `xs` (T,), each (n, T)."""
        if xs.size == 1:  # (the time integration's moving points, one at a time)
            k = int(self.span(xs[0]))
            h = self.edges[k + 1] - self.edges[k]
            u = (float(xs[0]) - self.edges[k]) / h
            w = np.array(
                [[math.perm(p, o) * u ** (p - o) / h**o if p >= o else 0.0 for o in orders]
                 for p in range(4)]
            )  # fmt: skip
            both = self.poly[k] @ w  # (n, orders)
            return [both[:, i : i + 1] for i in range(len(orders))]
        out = [np.empty((self.count, xs.size)) for _ in orders]
        e = self.span(xs)
        for k in e[:1] if xs.size == 1 else np.unique(e):
            at = e == k
            h = self.edges[k + 1] - self.edges[k]
            u = (xs[at] - self.edges[k]) / h
            powers = np.stack([np.ones_like(u), u, u * u, u * u * u])  # (4, T_k)
            for i, order in enumerate(orders):
                rows = np.zeros((4, powers.shape[1]))  # d^order/du^order of each power
                for p in range(order, 4):
                    rows[p] = math.perm(p, order) * powers[p - order]
                out[i][:, at] = (self.poly[k] @ rows) / h**order
        return out

    @property
    def mean_square(self) -> Real:
        """``integral phi_m^2 dx / L`` per mode (`square`)."""
        return self.square

    def along(
        self, x0: Real, v: float, span: NDArray[np.int64]
    ) -> tuple[Complex, NDArray[np.int64], Complex, NDArray[np.int64]]:
        """`ModeSet.along`: on an element a cubic in time, four terms per mode (``s = 0``,
        degrees 0 to 3)."""
        e = np.asarray(span)
        h = self.edges[e + 1] - self.edges[e]
        u0, rate = (np.asarray(x0, dtype=float) - self.edges[e]) / h, v / h
        # (u0 + rate t)^k = sum_j binom(k, j) u0^(k - j) rate^j t^j
        expand = np.zeros((e.size, 4, 4))  # [i, j, k]
        for k in range(4):
            for j in range(k + 1):
                expand[:, j, k] = math.comb(k, j) * u0 ** (k - j) * rate**j
        n = self.count
        a = np.einsum("imk,ijk->imj", self.poly[e], expand)  # (S, n, 4): mode by degree
        degree = np.tile(np.arange(4, dtype=np.int64), n)
        return (
            np.zeros(4 * n, complex), degree, a.reshape(e.size, 4 * n).astype(complex),
            np.repeat(np.arange(n), 4),
        )  # fmt: skip


def hermite_modes(
    stations: Real,
    frequencies: Real,
    masses: Real,
    damping_ratios: Real,
    shapes: Real,
    slopes: Real | None = None,
) -> HermiteModes:
    """An imported modal model as `HermiteModes`.

    Parameters
    ----------
    stations : ndarray, shape (S,)
        Increasing positions from 0 to the beam's length, m.
    frequencies : ndarray, shape (n,)
        Natural frequencies, Hz, ascending.
    masses : ndarray, shape (n,)
        Modal masses, kg (for the shapes' scaling).
    damping_ratios : ndarray, shape (n,)
        Modal damping ratios, -.
    shapes : ndarray, shape (n, S)
        Each mode's deflection at the stations, m per unit modal coordinate.
    slopes : ndarray, shape (n, S), optional
        Each mode's slope at the stations, rad per unit modal coordinate; by default those of
        the not-a-knot cubic spline through the shapes (the interpolant is then that spline).
    """
    x = np.asarray(stations, dtype=float)
    P = np.asarray(shapes, dtype=float).reshape(-1, x.size)
    if slopes is None and x.size == 2:  # (a spline needs three points: a straight line)
        D = np.repeat(np.diff(P) / np.diff(x), 2, axis=1)
    elif slopes is None:
        D = CubicSpline(x, P, axis=1).derivative()(x)
    else:
        D = np.asarray(slopes, dtype=float).reshape(P.shape)
    h = np.diff(x)
    p0, p1, d0, d1 = P[:, :-1], P[:, 1:], D[:, :-1] * h, D[:, 1:] * h
    poly = np.stack([p0, d0, 3 * (p1 - p0) - 2 * d0 - d1, 2 * (p0 - p1) + d0 + d1], axis=-1)
    poly = np.ascontiguousarray(poly.transpose(1, 0, 2))  # (E, n, 4)
    nodes, weights = _GAUSS
    u = 0.5 * (nodes + 1.0)
    phi = poly @ (u[None, :] ** np.arange(4)[:, None])  # (E, n, G)
    square = np.einsum("e,eng,g->n", 0.5 * h, phi**2, weights) / (x[-1] - x[0])
    omega = 2.0 * np.pi * np.asarray(frequencies, dtype=float)
    mass, zeta = np.asarray(masses, dtype=float), np.asarray(damping_ratios, dtype=float)
    return HermiteModes(omega, mass, zeta, x, False, poly, square)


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
    mass_per_length: float = 1.0,
    damping_ratio: float = 0.0,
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
    mass_per_length : float
        ``rho A``, kg/m: every modal mass is ``rho A L / 2``.
    damping_ratio : float
        Every mode's damping ratio, -.
    """
    ends = (str(supports[0]), str(supports[1]))
    modes = _modes(int(n), tuple(float(h) for h in spans), ends, float(stiffness_per_mass))
    return replace(
        modes, mass=modes.mass * mass_per_length, zeta=np.full(modes.count, damping_ratio)
    )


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
        return _analytic(beta**2 * np.sqrt(ratio), beta, edges, coef, True)
    beta = _wavenumbers(n, spans, supports)
    sv = np.linalg.svd(conditions(beta, spans, supports), compute_uv=False)
    worst = float((sv[:, -1] / sv[:, 0]).max())
    if worst > _NULL:  # a sign change of rounding, not a root: never return a wrong mode
        raise SolverError(
            f"the modes of spans {list(spans)} with ends {list(supports)} are singular to "
            f"rounding (conditions {worst:.3g} from singular at a root)"
        )
    coef = _shapes(beta, spans, supports)
    return _analytic(beta**2 * np.sqrt(ratio), beta, edges, coef, False)


def _analytic(omega: Real, beta: Real, edges: Real, coef: Real, sines: bool) -> Modes:
    """Analytic modes per unit mass per length and undamped (`beam_modes` scales them)."""
    n = omega.size
    return Modes(omega, np.full(n, 0.5 * edges[-1]), np.zeros(n), edges, sines, beta, coef)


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
