"""The beam's static flexibility: influence lines and the residual of truncated modes.

``G(x, xi)`` is the static deflection at ``x`` (m, downward) under a unit downward force at
``xi`` (m/N), of the Euler-Bernoulli beam ``EI w'''' = f`` with its end and intermediate
supports. By Maxwell's reciprocity ``G(x, xi) = G(xi, x)``, so the influence line of a fixed
point ``x`` (the deflection there as a load moves) is the deflection shape under a unit force
at ``x``: a cubic in ``xi`` between the supports and ``x``. With the first n modes
``G = sum_m phi_m(x) phi_m(xi) / (M_m omega_m^2)`` over all modes, so the modes left out add

    R(x, xi) = G(x, xi) - sum_{m <= n} phi_m(x) phi_m(xi) / (M_m omega_m^2),

the residual flexibility the static correction adds at every point force (Craig and Kurdila,
*Fundamentals of Structural Dynamics*, 2nd ed., 2006, section 14.5: the mode-acceleration
method).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import comb

import numpy as np
from numpy.typing import NDArray

from solver.models import Beam

Real = NDArray[np.float64]

#: Points closer than this share of the length are one node of an influence line.
_SAME = 1e-12


@dataclass(frozen=True)
class Influence:
    """``G(x, xi)`` of one point x as a function of ``xi``: cubic on each piece.

    Parameters
    ----------
    edges : ndarray, shape (P + 1,)
        Piece ends from 0 to the length, m: the supports and x.
    coef : ndarray, shape (P, 4)
        ``G = sum_k coef[p, k] u**k`` on piece p, ``u = (xi - edges[p]) / h_p`` in [0, 1], m/N.
    """

    edges: Real
    coef: Real

    def piece(self, xi: Real) -> NDArray[np.int64]:
        """Index of the piece holding each `xi` (m)."""
        p = np.searchsorted(self.edges, np.asarray(xi, dtype=float), side="right") - 1
        return np.clip(p, 0, self.coef.shape[0] - 1)

    def __call__(self, xi: float | Real) -> Real:
        """``G(x, xi)`` at `xi` (m), m/N."""
        xs = np.atleast_1d(np.asarray(xi, dtype=float))
        p = np.clip(np.searchsorted(self.edges, xs, side="right") - 1, 0, self.coef.shape[0] - 1)
        u = (xs - self.edges[p]) / np.diff(self.edges)[p]
        c = self.coef[p]
        return ((c[:, 3] * u + c[:, 2]) * u + c[:, 1]) * u + c[:, 0]

    def along(self, x0: Real, v: float, piece: NDArray[np.int64]) -> Real:
        """``G(x, x0_i + v t)`` on pieces `piece` from starts `x0` (m, shape (S,)) as
        polynomials in t: coefficients of ``t**k``, k = 0..3 (m/N per s^k), shape (S, 4)."""
        a = self.edges[piece]
        h = self.edges[piece + 1] - a
        u0, du = (np.asarray(x0, dtype=float) - a) / h, v / h
        c = self.coef[piece]  # (S, 4)
        out = np.zeros((u0.size, 4))
        for k in range(4):
            for m in range(k + 1):  # (u0 + du t)^k
                out[:, m] += c[:, k] * comb(k, m) * u0 ** (k - m) * du**m
        return out


def influence(beam: Beam, x: float) -> Influence:
    """The influence line of the deflection at `x` (m): the beam's static deflection shape
    under a unit downward force at `x`, m/N."""
    length = beam.length
    supports = np.cumsum((0.0, *beam.span_lengths))
    supports[-1] = length
    nodes = np.unique(np.concatenate([supports, [x]]))
    nodes = nodes[np.concatenate([[True], np.diff(nodes) > _SAME * length])]
    load = int(np.argmin(np.abs(nodes - x)))
    pieces = nodes.size - 1
    h = np.diff(nodes)
    ei = beam.youngs_modulus * beam.second_moment_of_area
    size = 4 * pieces
    rows: list[Real] = []
    rhs: list[float] = []

    def value(p: int, d: int, end: bool) -> Real:
        """The row giving ``d^d w / dxi^d`` of piece p at its start or end."""
        row = np.zeros(size)
        for k in range(d, 4):
            fall = float(np.prod(np.arange(k - d + 1, k + 1)))  # k! / (k - d)!
            row[4 * p + k] = fall * (1.0 if end else (1.0 if k == d else 0.0)) / h[p] ** d
        return row

    def condition(row: Real, b: float = 0.0) -> None:
        rows.append(row)
        rhs.append(b)

    kept = {"pinned": (0, 2), "clamped": (0, 1), "free": (2, 3)}
    for side, (p, end, node) in enumerate(((0, False, 0), (pieces - 1, True, pieces))):
        kind = beam.supports[side]
        for d in kept[kind]:
            shear = d == 3 and node == load
            condition(value(p, d, end), (1.0 if side == 0 else -1.0) / ei if shear else 0.0)
    for node in range(1, pieces):
        left, right = node - 1, node
        on_support = bool(np.any(np.abs(supports[1:-1] - nodes[node]) <= _SAME * length))
        if on_support:
            condition(value(left, 0, True))
            condition(value(right, 0, False))
            derivatives: tuple[int, ...] = (1, 2)
        else:
            derivatives = (0, 1, 2, 3)
        for d in derivatives:
            jump = 1.0 / ei if d == 3 and node == load else 0.0  # (none on a support)
            condition(value(right, d, False) - value(left, d, True), jump)
    coef = np.linalg.solve(np.array(rows), np.array(rhs)).reshape(pieces, 4)
    return Influence(nodes, coef)


def flexibility(lines: Sequence[Influence], ys: Real) -> Real:
    """``G(x_i, y_j)`` from the influence lines of the points x_i, m/N, shape
    (len(lines), len(ys))."""
    return np.array([line(np.asarray(ys, dtype=float)) for line in lines])
