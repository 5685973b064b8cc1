"""What one segment of a subsystem's base motion gives every absorber design alike, and the
particular response of each design to it (for `solver.batch`)."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from solver.expsum import RESONANCE, ExpSum, Real, concat, reach

#: Base-motion terms below this fraction of the total amplitude are dropped (a term's amplitude
#: is its largest on the segment: a growing one's at the segment's end).
PRUNE = 1e-10


def _pairs(g: ExpSum) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Basis of the particular response: each input term k with degrees p = 0..q_k."""
    if g.s.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    parent = np.repeat(np.arange(g.s.size), g.q + 1)
    first = np.cumsum(np.concatenate([[0], g.q[:-1] + 1]))
    degree = np.arange(parent.size) - np.repeat(first, g.q + 1)
    return parent, degree


@dataclass(frozen=True)
class Segment:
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
    def of(cls, y: ExpSum, length: float, m1: float, k1: float, c1: float) -> Segment:
        """Segment of duration `length` (s) with base motion `y` (displacement, m), under the
        subsystem of mass `m1` (kg), stiffness `k1` (N/m) and damping `c1` (N s/m)."""
        both = _prune(concat(y, y.derivative()), length)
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


@numba.njit(
    "void(c16[:, :, ::1], c16[:, :, ::1], c16[:, ::1], c16[::1], c16[::1], i8[::1], i8[::1],"
    " f8[::1], f8, c16[:, :, ::1])",
    cache=True,
)
def particular(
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


def _derivative_coupling(qd: NDArray[np.int64], parent: NDArray[np.int64]) -> Real:
    """``up_i``: the derivative of pair i + 1 (``t**q exp(s t)``, q > 0) contributes
    ``q t**(q-1) exp(s t)`` to pair i, the next lower degree of the same term (0 at the end)."""
    up = np.zeros(qd.size)
    same = parent[1:] == parent[:-1]
    up[:-1] = np.where(same, qd[1:], 0)
    return up


def _prune(e: ExpSum, length: float) -> ExpSum:
    """`e` without the terms below `PRUNE` of the total amplitude over ``[0, length]`` (s)."""
    amp = np.abs(e.a).max(axis=0) * reach(e.s, e.q, length)
    keep = amp >= PRUNE * amp.sum()
    return ExpSum(e.s[keep], e.q[keep], e.a[:, keep])


def _falling(q: int, p: int) -> float:
    """``q! / p!``."""
    out = 1.0
    for i in range(p + 1, q + 1):
        out *= i
    return out
