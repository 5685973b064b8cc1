"""The casadi twin of the closed form: a subsystem's history as a function of its absorber.

Real arithmetic only (casadi has no complex numbers, no symbolic eigen-decomposition, and its
``expm`` needs a plugin the PyPI wheel lacks):

- the particular part ``Re sum_k H(s_k) g_k exp(s_k t)`` uses the closed-form transfer
  functions of the two-mass subsystem, with complex numbers carried as (re, im) pairs and the
  constant ``exp(s_k t)`` as numeric matrices;
- the homogeneous part ``expm(A t) r`` uses a matrix exponential made of casadi operations:
  a Taylor polynomial with scaling and squaring, stepped along the uniform grid.

Under one-way coupling the base motion does not depend on the absorber, so it is computed once
by `solver.closed_form.base_motions`. Values match the numpy path to about 1e-12 relative and
derivatives come from casadi's automatic differentiation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from optim.problem import DesignProblem, log_box
from solver import closed_form
from solver.expsum import ExpSum, concat
from solver.models import Coupling, Scenario

Real = NDArray[np.float64]

#: Samples per period of the highest frequency kept on the twin's grid.
SAMPLES_PER_PERIOD = 10
#: Base-motion terms above the grid's cut hold at most this fraction of its amplitude.
TAIL = 1e-2
#: Taylor order of the matrix exponential (after scaling to norm <= 1/2: error < 1e-17).
TAYLOR = 14
#: Channels the twin can produce.
CHANNELS = (
    "displacement",
    "velocity",
    "acceleration",
    "relative_displacement",
    "absorber_stroke",
)


def supported(scn: Scenario) -> bool:
    """Whether the twin covers `scn`: one-way coupling on the closed-form path."""
    return closed_form.applies(scn) and scn.coupling == Coupling.one_way


@dataclass(frozen=True)
class Samples:
    """Where the twin samples one scenario: per segment a uniform grid, then extra times.

    `count[i]` samples spaced `step[i]` from the segment start, then `extra[i]` (local, s).
    """

    start: list[float]
    step: list[float]
    count: list[int]
    extra: list[Real]

    def local(self, i: int) -> Real:
        """Local sample times of segment i, s, in output order."""
        return np.concatenate([self.step[i] * np.arange(self.count[i]), self.extra[i]])

    def global_times(self) -> Real:
        """All sample times from t = 0, s, in output order."""
        return np.concatenate([self.start[i] + self.local(i) for i in range(len(self.start))])


class Twin:
    """Symbolic histories of `problem`'s subsystem for ``z = log(mass, stiffness, damping)``.

    Parameters
    ----------
    problem : the design problem; every scenario must be `supported`.
    """

    def __init__(self, problem: DesignProblem) -> None:
        self.problem = problem
        for i, scn in enumerate(problem.scenarios):
            if not supported(scn):
                raise ValueError(
                    f"scenarios[{i}]: the casadi twin needs one-way coupling and the closed form"
                )
        j = problem.subsystem
        self.subs = [scn.subsystems[j] for scn in problem.scenarios]
        self.bases = [closed_form.base_motions(scn, j) for scn in problem.scenarios]
        for i, segs in enumerate(self.bases):
            if any(y.q.any() for _, _, y in segs):
                raise ValueError(
                    f"scenarios[{i}]: the base motion is resonant (an undamped beam forced at "
                    "its own frequency); the twin needs plain exponentials"
                )
        lo, hi, _ = log_box(problem)
        self.box_hi = np.exp(hi)
        self.box_lo = np.exp(lo)

    def grid(self, i: int, extra: Sequence[float] = ()) -> Samples:
        """Sample times of scenario i: a uniform grid per segment plus `extra` global times."""
        sub = self.subs[i]
        w_sub = math.sqrt((sub.stiffness + self.box_hi[1]) / sub.mass)
        w_abs = math.sqrt(self.box_hi[1] / self.box_lo[0])
        starts, steps, counts, extras = [], [], [], []
        extra_arr = np.unique(np.asarray(extra, float))
        for start, length, y in self.bases[i]:
            w = max(_cut(y, TAIL), min(w_abs, 2 * w_sub))
            n = int(max(16, math.ceil(length * w * SAMPLES_PER_PERIOD / (2 * math.pi)) + 1))
            inside = extra_arr[(extra_arr >= start) & (extra_arr <= start + length)] - start
            starts.append(start)
            steps.append(length / (n - 1))
            counts.append(n)
            extras.append(inside)
        return Samples(starts, steps, counts, extras)

    def function(self, channels: Sequence[str], samples: Sequence[Samples]) -> ca.Function:
        """casadi Function ``z (3) -> [channel values at every sample of every scenario]``.

        Outputs are one column per channel, scenarios stacked in order. A small SX core maps
        ``z`` to transfer-function coefficients and homogeneous samples; the constant
        ``exp(s_k t_j)`` matrices multiply them as one MX product each.
        """
        for c in channels:
            if c not in CHANNELS:
                raise ValueError(f"`channels`: unknown {c!r}; choose from {CHANNELS}")
        zs = ca.SX.sym("z", 3)
        z = ca.MX.sym("z", 3)
        outs: list[list[ca.MX]] = [[] for _ in channels]
        for i, smp in enumerate(samples):
            coef, hom, basis, const = self._scenario(i, ca.exp(zs), channels, smp)
            core = ca.Function(f"core{i}", [zs], coef + hom)
            res = core(z)
            n = len(channels)
            for k in range(n):
                outs[k].append(ca.mtimes(basis, res[k]) + res[n + k] + ca.DM(const[k]))
        return ca.Function("twin", [z], [ca.vertcat(*o) for o in outs])

    def _scenario(
        self, i: int, p: ca.SX, channels: Sequence[str], smp: Samples
    ) -> tuple[list[ca.SX], list[ca.SX], ca.DM, list[Real]]:
        """Per channel: coefficients, homogeneous samples; the basis and constant parts."""
        sub = self.subs[i]
        m1, k1, c1 = sub.mass, sub.stiffness, sub.damping
        ma, ka, cadamp = p[0], p[1], p[2]
        A = ca.SX(4, 4)
        A[0, 1] = 1
        A[2, 3] = 1
        A[1, 0] = -(k1 + ka) / m1
        A[1, 1] = -(c1 + cadamp) / m1
        A[1, 2] = ka / m1
        A[1, 3] = cadamp / m1
        A[3, 0] = ka / ma
        A[3, 1] = cadamp / ma
        A[3, 2] = -ka / ma
        A[3, 3] = -cadamp / ma
        norm = _norm_bound(m1, k1, c1, self.box_lo, self.box_hi)
        x0 = ca.SX.zeros(4)
        coefs: list[list[ca.SX]] = [[] for _ in channels]
        homs: list[list[ca.SX]] = [[] for _ in channels]
        consts: list[list[Real]] = [[] for _ in channels]
        blocks = []
        for seg, (_, length, y) in enumerate(self.bases[i]):
            t = smp.local(seg)
            both = concat(y, y.derivative())
            s = both.s
            g = (k1 * both.a[0] + c1 * both.a[1]) / m1  # forcing of the X'' equation, m/s^2
            y_vals = y(t)[0] if y.s.size else np.zeros(t.size)
            hx, hxa = _transfer(s, m1, k1, c1, ma, ka, cadamp)
            px = _cmul(hx, g)  # particular X coefficients
            pxa = _cmul(hxa, g)
            pv, pva = _cmul(px, s), _cmul(pxa, s)
            pacc = _cmul(pv, s)
            state_p0 = ca.vertcat(ca.sum1(px[0]), ca.sum1(pv[0]), ca.sum1(pxa[0]), ca.sum1(pva[0]))
            r = x0 - state_p0
            xh = _homogeneous(A, r, smp.step[seg], smp.count[seg], smp.extra[seg], norm)
            e = np.exp(np.multiply.outer(t, s))  # T x K
            blocks.append(ca.DM(np.hstack([e.real, -e.imag])))
            for k, name in enumerate(channels):
                zero = np.zeros(t.size)
                if name == "displacement":
                    c, h, const = px, xh[0, :].T, zero
                elif name == "velocity":
                    c, h, const = pv, xh[1, :].T, zero
                elif name == "acceleration":
                    c, h, const = pacc, ca.mtimes(A[1, :], xh).T, zero
                elif name == "relative_displacement":
                    c, h, const = px, xh[0, :].T, -y_vals
                else:
                    c = (pxa[0] - px[0], pxa[1] - px[1])
                    h, const = (xh[2, :] - xh[0, :]).T, zero
                coefs[k].append(ca.vertcat(c[0], c[1]))
                homs[k].append(h)
                consts[k].append(const)
            eL = np.exp(s * length)
            end_p = ca.vertcat(
                *[
                    ca.dot(ca.DM(eL.real), c[0]) - ca.dot(ca.DM(eL.imag), c[1])
                    for c in (px, pv, pxa, pva)
                ]
            )
            x0 = end_p + ca.mtimes(_expm(A * length, norm * length), r)
        return (
            [ca.vertcat(*c) for c in coefs],
            [ca.vertcat(*h) for h in homs],
            ca.diagcat(*blocks),
            [np.concatenate(c) for c in consts],
        )


def _cut(y: ExpSum, tail: float) -> float:
    """Lowest |Im s| (rad/s) above which the terms of `y` hold at most `tail` of its amplitude."""
    if y.s.size == 0:
        return 0.0
    amp = np.abs(y.a).max(axis=0)
    w = np.abs(y.s.imag)
    order = np.argsort(w)
    above = np.cumsum(amp[order][::-1])[::-1]
    ok = above <= tail * amp.sum()
    first = int(np.argmax(ok)) if ok.any() else w.size
    return float(w[order[first - 1]]) if first > 0 else 0.0


def _norm_bound(m1: float, k1: float, c1: float, lo: Real, hi: Real) -> float:
    """Upper bound of the infinity norm of the state matrix over the search box, 1/s."""
    row2 = (k1 + 2 * hi[1] + c1 + 2 * hi[2]) / m1
    row4 = 2 * (hi[1] + hi[2]) / lo[0]
    return max(1.0, row2, row4)


def _expm(M: ca.SX, bound: float) -> ca.SX:
    """``expm(M)`` by a Taylor polynomial after scaling ``||M|| <= bound`` to at most 1/2."""
    squarings = max(0, math.ceil(math.log2(max(bound, 1e-300) / 0.5)))
    S = M / (2.0**squarings)
    eye = ca.SX.eye(M.shape[0])
    E = eye
    for k in range(TAYLOR, 0, -1):  # Horner: I + S/1 (I + S/2 (I + ...))
        E = eye + ca.mtimes(S, E) / k
    for _ in range(squarings):
        E = ca.mtimes(E, E)
    return E


def _homogeneous(A: ca.SX, r: ca.SX, step: float, count: int, extra: Real, norm: float) -> ca.SX:
    """``expm(A t) r`` on ``t = j step`` (j < count), then on the `extra` times: 4 x T.

    The uniform part uses blocks: powers ``expm(A step)^i`` for i < 64 stacked once, and one
    product per block of 64 samples.
    """
    width = min(64, count)
    phi = _expm(A * step, norm * step)
    powers = [ca.SX.eye(4)]
    for _ in range(width - 1):
        powers.append(ca.mtimes(phi, powers[-1]))
    stacked = ca.vertcat(*powers)  # (4 width) x 4
    jump = ca.mtimes(phi, powers[-1])  # expm(A step width)
    cols = []
    x = r
    for b in range(0, count, width):
        block = ca.reshape(ca.mtimes(stacked, x), 4, width)
        cols.append(block[:, : min(width, count - b)])
        x = ca.mtimes(jump, x)
    grid = ca.horzcat(*cols)
    # an extra time steps from the grid sample just before it: a short, cheap exponential
    for t in extra:
        j = min(int(float(t) // step), count - 1)
        dt = float(t) - j * step
        cols.append(ca.mtimes(_expm(A * dt, norm * dt), grid[:, j]))
    return ca.horzcat(*cols)


def _transfer(
    s: NDArray[np.complex128],
    m1: float,
    k1: float,
    c1: float,
    ma: ca.SX,
    ka: ca.SX,
    cadamp: ca.SX,
) -> tuple[tuple[ca.SX, ca.SX], tuple[ca.SX, ca.SX]]:
    """``H_X(s) = M1 D_a / Q`` and ``H_XA(s) = M1 N_a / Q`` per unit forcing of X''.

    ``D_a = MA s^2 + CA s + KA``, ``N_a = CA s + KA``,
    ``Q = (M1 s^2 + (C1 + CA) s + K1 + KA) D_a - N_a^2``.
    """
    sr, si = ca.DM(s.real), ca.DM(s.imag)
    s2r, s2i = sr * sr - si * si, 2 * sr * si
    da = (ma * s2r + cadamp * sr + ka, ma * s2i + cadamp * si)
    na = (cadamp * sr + ka, cadamp * si)
    b = (m1 * s2r + (c1 + cadamp) * sr + k1 + ka, m1 * s2i + (c1 + cadamp) * si)
    bd = _cmul(b, da)
    nn = _cmul(na, na)
    q = (bd[0] - nn[0], bd[1] - nn[1])
    return _cdiv((m1 * da[0], m1 * da[1]), q), _cdiv((m1 * na[0], m1 * na[1]), q)


def _cmul(
    a: tuple[ca.SX, ca.SX], b: tuple[ca.SX, ca.SX] | NDArray[np.complex128]
) -> tuple[ca.SX, ca.SX]:
    br, bi = (ca.DM(b.real), ca.DM(b.imag)) if isinstance(b, np.ndarray) else b
    return (a[0] * br - a[1] * bi, a[0] * bi + a[1] * br)


def _cdiv(a: tuple[ca.SX, ca.SX], b: tuple[ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    den = b[0] * b[0] + b[1] * b[1]
    return ((a[0] * b[0] + a[1] * b[1]) / den, (a[1] * b[0] - a[0] * b[1]) / den)
