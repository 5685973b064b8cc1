"""The subsystem and its absorbers: one model, written once in plain arithmetic.

    M1 X'' + C1 (X' - Y') + K1 (X - Y) + CA (X' - XA') + KA (X - XA) = 0
    MA XA'' + CA (XA' - X') + KA (XA - X) = 0

with base motion Y. Every path takes these equations from here: `solver.system` (numpy, the
closed form and the time integration), `solver.batch` (its compiled kernels, through the
numba copies `*_compiled`) and the optimisers' casadi twin (`optim.twin`, on symbols; complex
values as `Pair`). The functions use only ``+ - * /`` on their arguments, so the same text
serves floats, numpy arrays, casadi symbols and numba. The state matrix takes any number of
absorbers; the dynamic stiffness, the quartic and the transfer functions are the closed forms
of one absorber, which the batch's kernels and the twin specialise on.

States are ``(X, X', XA, XA')``; masses in kg, stiffnesses in N/m, dampings in N s/m.
"""

from __future__ import annotations

from typing import Any

import numba

#: An expression: a float, a numpy array, a casadi symbol or a `Pair` of them.
Expr = Any


def state_rows(
    m1: Expr, k1: Expr, c1: Expr, *absorbers: tuple[Expr, Expr, Expr]
) -> list[list[Expr]]:
    """The state matrix ``A`` of ``x' = A x + b_y Y + b_v Y'`` as rows, for the subsystem with
    any number of `absorbers` ``(MA, KA, CA)`` (none: the bare subsystem); states
    ``(X, X', XA_1, XA_1', XA_2, ...)``. A tuned mass damper on the beam is this with no
    absorber: a mass on a spring and damper whose base is the beam."""
    size = 2 + 2 * len(absorbers)
    stiffness, damping = k1, c1
    for _, ka, ca in absorbers:
        stiffness, damping = stiffness + ka, damping + ca
    velocity = [0.0] * size
    velocity[1] = 1.0
    subsystem = [-stiffness / m1, -damping / m1]
    for _, ka, ca in absorbers:
        subsystem += [ka / m1, ca / m1]
    rows = [velocity, subsystem]
    for i, (ma, ka, ca) in enumerate(absorbers):
        own = 2 + 2 * i
        rate, accel = [0.0] * size, [0.0] * size
        rate[own + 1] = 1.0
        accel[0], accel[1], accel[own], accel[own + 1] = ka / ma, ca / ma, -ka / ma, -ca / ma
        rows += [rate, accel]
    return rows


def base_input(m1: Expr, k1: Expr, c1: Expr) -> tuple[Expr, Expr]:
    """The base motion's forcing of the ``X''`` equation: ``(K1 / M1) Y + (C1 / M1) Y'``,
    as the weights of Y and Y' (1/s^2, 1/s)."""
    return k1 / m1, c1 / m1


def dynamic_stiffness(
    s: Expr, m1: Expr, k1: Expr, c1: Expr, ma: Expr, ka: Expr, ca: Expr
) -> tuple[Expr, Expr, Expr]:
    """``D(s) = M s^2 + C s + K`` of the two masses on a rigid base: its diagonal ``d11``
    (subsystem), ``d22`` (absorber) and the coupling ``d12 = CA s + KA`` (``D`` holds
    ``-d12`` off the diagonal)."""
    d12 = ca * s + ka
    return (m1 * s + c1 + ca) * s + k1 + ka, d12, (ma * s + ca) * s + ka


def characteristic(
    m1: Expr, k1: Expr, c1: Expr, ma: Expr, ka: Expr, ca: Expr
) -> tuple[Expr, Expr, Expr, Expr]:
    """``det D(s) / (M1 MA) = s^4 + a3 s^3 + a2 s^2 + a1 s + a0``: ``(a3, a2, a1, a0)``."""
    top = m1 * ma
    return (
        (m1 * ca + ma * (c1 + ca)) / top,
        (m1 * ka + ma * (k1 + ka) + c1 * ca) / top,
        (c1 * ka + ca * k1) / top,
        k1 * ka / top,
    )


def transfer(
    s: Expr, m1: Expr, k1: Expr, c1: Expr, ma: Expr, ka: Expr, ca: Expr
) -> tuple[Expr, Expr]:
    """``H_X(s)``, ``H_XA(s)``: the response of X and XA to a unit ``exp(s t)`` forcing of
    the ``X''`` equation (m per m/s^2): ``M1 d22 / Q`` and ``M1 d12 / Q``,
    ``Q = d11 d22 - d12^2``."""
    d11, d12, d22 = dynamic_stiffness(s, m1, k1, c1, ma, ka, ca)
    q = d11 * d22 - d12 * d12
    return m1 * d22 / q, m1 * d12 / q


class Pair:
    """A complex number as a pair of real expressions (casadi has no complex numbers): the
    arithmetic `transfer` and `dynamic_stiffness` use, with reals (float, symbols) mixed in."""

    __slots__ = ("im", "re")

    def __init__(self, re: Expr, im: Expr) -> None:
        self.re, self.im = re, im

    @staticmethod
    def _of(x: Expr) -> Pair:
        return x if isinstance(x, Pair) else Pair(x, 0.0 * x)

    def __add__(self, other: Expr) -> Pair:
        o = Pair._of(other)
        return Pair(self.re + o.re, self.im + o.im)

    __radd__ = __add__

    def __sub__(self, other: Expr) -> Pair:
        o = Pair._of(other)
        return Pair(self.re - o.re, self.im - o.im)

    def __rsub__(self, other: Expr) -> Pair:
        return Pair._of(other) - self

    def __mul__(self, other: Expr) -> Pair:
        if not isinstance(other, Pair):
            return Pair(self.re * other, self.im * other)
        return Pair(
            self.re * other.re - self.im * other.im, self.re * other.im + self.im * other.re
        )

    __rmul__ = __mul__

    def __truediv__(self, other: Expr) -> Pair:
        if not isinstance(other, Pair):
            return Pair(self.re / other, self.im / other)
        den = other.re * other.re + other.im * other.im
        return Pair(
            (self.re * other.re + self.im * other.im) / den,
            (self.im * other.re - self.re * other.im) / den,
        )

    def __rtruediv__(self, other: Expr) -> Pair:
        return Pair._of(other) / self

    def __neg__(self) -> Pair:
        return Pair(-self.re, -self.im)


# the same arithmetic for the compiled kernels of `solver.batch`
characteristic_compiled = numba.njit(cache=True)(characteristic)
dynamic_stiffness_compiled = numba.njit(cache=True)(dynamic_stiffness)
