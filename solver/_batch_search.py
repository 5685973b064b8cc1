"""The batch's peak search (for `solver.batch`): bounds of the unsampled terms, the coarse
intervals that may hold the peak, their medium and fine samples and the refinement of every
local maximum that may be the peak. Compiled kernels (numba)."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import types
from numpy.typing import NDArray

from solver._kernels import C1, C2, F1, F2, I1, group_type
from solver.expsum import Real

#: Coarse samples per block whose largest sample the search reads first.
BLOCK = 16


class Coarse(NamedTuple):
    """The coarse samples: magnitudes `ax` (count, n), their maxima per `BLOCK` `blocks` and
    over all `best` (n,)."""

    ax: Real
    blocks: Real
    best: Real


class Margins(NamedTuple):
    """Per design, how far |x| may exceed the larger of two samples on the coarse, medium and
    fine steps (`margins`), in the quantity's unit."""

    coarse: Real
    medium: Real
    fine: Real


class Grids(NamedTuple):
    """``exp(s j h)`` of the shared exponents on the coarse grid `E`, across a coarse interval
    `M` (medium) and a medium one `F` (fine), and on the refinement's lattice `G`."""

    E: NDArray[np.complex128]
    M: NDArray[np.complex128]
    F: NDArray[np.complex128]
    G: NDArray[np.complex128]


class Basis(NamedTuple):
    """The shared basis ``t**qd exp(s t)``: exponents `s` (1/s) and degrees `qd`."""

    s: NDArray[np.complex128]
    qd: NDArray[np.int64]


class Designs(NamedTuple):
    """Per design (rows): coefficients on the basis `pc`, of its derivatives `d1`, `d2`, and
    the homogeneous coefficients `hc` of its poles `lam`."""

    pc: NDArray[np.complex128]
    d1: NDArray[np.complex128]
    d2: NDArray[np.complex128]
    hc: NDArray[np.complex128]
    lam: NDArray[np.complex128]


class Steps(NamedTuple):
    """The coarse, medium and fine steps and the segment's length, s."""

    h_c: float
    h_m: float
    h_f: float
    length: float


#: The compiled types of the groups, in the order of their fields.
COARSE_T = group_type(Coarse, F2, F2, F1)
MARGINS_T = group_type(Margins, F1, F1, F1)
GRIDS_T = group_type(Grids, C2, C2, C2, C2)
BASIS_T = group_type(Basis, C1, I1)
DESIGNS_T = group_type(Designs, C2, C2, C2, C2, C2)
STEPS_T = group_type(Steps, *(types.float64,) * 4)


@numba.njit("f8[:, ::1](f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[::1])", cache=True)
def margins(
    amp_p: Real, rate_p: Real, amp_h: Real, rate_h: Real, steps: Real
) -> Real:  # pragma: no cover - compiled
    """Per step h of `steps` (s) and design, how far |x| may exceed the larger of two samples
    h apart: (len(steps), n).

    Split x into terms it resolves, whose chord error is at most ``h**2 / 8 max|x''|``, and the
    rest, which may add its amplitude at either sample and between: each term, of amplitude a
    and rate r (shared `amp_p` (n, K) at `rate_p`, each design's own `amp_h` at `rate_h`),
    counts with the smaller of ``a (r h)**2 / 8`` and ``2 a``.
    """
    n, K = amp_p.shape
    out = np.zeros((steps.size, n))
    for i in range(steps.size):
        h = steps[i]
        cost = np.minimum((rate_p * h) ** 2 / 8.0, 2.0)
        for d in range(n):
            acc = 0.0
            for k in range(K):
                acc += amp_p[d, k] * cost[k]
            for p in range(amp_h.shape[1]):
                acc += amp_h[d, p] * min((rate_h[d, p] * h) ** 2 / 8.0, 2.0)
            out[i, d] = acc
    return out


#: Pole samples between exact exponentials in the kernels' recurrences (bounds the rounding).
RESTART = 64


@numba.njit("void(f8[:, ::1], c16[:, ::1], c16[:, ::1], f8, f8[:, ::1], f8[::1])", cache=True)
def add_poles_abs(
    x: Real,
    hc: NDArray[np.complex128],
    lam: NDArray[np.complex128],
    h: float,
    blocks: Real,
    best: Real,
) -> None:  # pragma: no cover - compiled
    """``x[i, n] = |x[i, n] + Re(hc[n] . exp(lam[n] i h))|`` in place; ``blocks[b, n]`` the
    largest over each `BLOCK` samples, ``best[n]`` over all (a NaN sticks). The exponentials
    advance by one product per sample, restarting from an exact one every `RESTART`
    samples."""
    count, n = x.shape
    P = hc.shape[1]
    zr, zi = np.empty((P, n)), np.empty((P, n))  # hc exp(lam t), pole-major
    step = np.exp(lam * h).T.copy()
    sr, si = step.real.copy(), step.imag.copy()
    for i in range(count):
        if i % RESTART == 0:
            z = (hc * np.exp(lam * (i * h))).T
            zr[:], zi[:] = z.real, z.imag
        row = x[i]
        for p in range(P):
            for d in range(n):
                row[d] += zr[p, d]
                r = zr[p, d] * sr[p, d] - zi[p, d] * si[p, d]
                zi[p, d] = zr[p, d] * si[p, d] + zi[p, d] * sr[p, d]
                zr[p, d] = r
        top = blocks[i // BLOCK]
        if i % BLOCK == 0:
            top[:] = 0.0
        for d in range(n):
            v = abs(row[d])
            row[d] = v
            if v > top[d] or v != v:
                top[d] = v
    best[:] = 0.0
    for b in range(blocks.shape[0]):
        for d in range(n):
            v = blocks[b, d]
            if v > best[d] or v != v:
                best[d] = v


@numba.njit("Tuple((i8[::1], i8[::1]))(f8[:, ::1], f8[:, ::1], f8[::1], f8[::1])", cache=True)
def reaching(
    ax: Real, blocks: Real, best: Real, margin: Real
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:  # pragma: no cover - compiled
    """Per design n, the coarse intervals ``[i, i + 1]`` whose bound
    ``max(ax[i, n], ax[i + 1, n]) + margin[n]`` reaches ``best[n]`` (a bound that is not a
    number reaches), in time order: ``starts[offsets[n]:offsets[n + 1]]``. `blocks` holds the
    largest sample of each `BLOCK`: only the blocks that reach are read sample by sample. Each
    reaching sample opens its two intervals."""
    count, n = ax.shape
    offsets, at = np.zeros(n + 1, np.int64), np.zeros(n, np.int64)
    samples = np.empty(0, np.int64)
    for fill in (False, True):  # count each design's reaching samples, then list them
        for b in range(blocks.shape[0]):
            for d in range(n):
                if not blocks[b, d] + margin[d] < best[d]:
                    for i in range(b * BLOCK, min((b + 1) * BLOCK, count)):
                        if ax[i, d] + margin[d] < best[d]:
                            continue
                        if fill:
                            samples[at[d]] = i
                            at[d] += 1
                        else:
                            offsets[d + 1] += 1
        if not fill:
            offsets = np.cumsum(offsets)
            at, samples = offsets[:-1].copy(), np.empty(offsets[-1], np.int64)
    starts, out = np.empty(2 * samples.size, np.int64), np.zeros(n + 1, np.int64)
    m = 0
    for d in range(n):
        first = m
        for c in range(offsets[d], offsets[d + 1]):
            for w in range(samples[c] - 1, samples[c] + 1):
                if 0 <= w < count - 1 and (m == first or starts[m - 1] < w):
                    starts[m] = w
                    m += 1
        out[d + 1] = m
    return starts[:m], out


@numba.njit(cache=True)
def _refine(
    t: float,
    base: NDArray[np.complex128],
    G: NDArray[np.complex128],
    x0: float,
    xm: float,
    xp: float,
    h: float,
    length: float,
    qd: NDArray[np.int64],
    designs: Designs,
    d: int,
) -> float:  # pragma: no cover - compiled
    """|x| at the peak near the sample `x0` at `t` (s) whose neighbours `h` (s) away are `xm`
    and `xp` (not a number: unknown), for design d's ``x = Re(pc . t**qd exp(s t) + hc .
    exp(lam t))`` with derivatives' coefficients `d1`, `d2` (rows d of `designs`): from the
    vertex of the parabola through the three samples (else after one Newton step), the
    extremum of the local quadratic model on the exact derivatives. The basis is evaluated on
    a lattice around `t`: ``exp(s t)`` is `base`, ``G[L + m] = exp(s m h / L)`` for
    ``|m| <= L``."""
    pc, d1, d2 = designs.pc[d], designs.d1[d], designs.d2[d]
    hc, lam = designs.hc[d], designs.lam[d]
    L = (G.shape[0] - 1) // 2
    delta = h / L
    lo, hi = -min(L, int(np.floor(t / delta))), min(L, int(np.floor((length - t) / delta)))
    m, newton = 0, 1
    den = xm - 2.0 * x0 + xp
    if den * x0 < 0.0 and abs(xm - xp) <= -2.0 * np.sign(x0) * den:  # a vertex within h
        m = min(max(int(np.floor(0.5 * L * (xm - xp) / den + 0.5)), lo), hi)
        newton = 0
    for step in range(newton + 1):
        v = g = gg = 0.0
        tm = t + m * delta
        for k in range(qd.size):
            e = base[k] * G[L + m, k] * tm ** qd[k]
            v += (pc[k] * e).real
            g += (d1[k] * e).real
            gg += (d2[k] * e).real
        for p in range(lam.size):
            e = hc[p] * np.exp(lam[p] * tm)
            v += e.real
            e *= lam[p]
            g += e.real
            gg += (e * lam[p]).real
        dt = -g / gg if gg != 0.0 else np.nan
        if step < newton and np.isfinite(dt):  # a Newton step on x' = 0, to the lattice
            m = min(max(int(np.floor(dt / delta + 0.5)), lo), hi)
            continue
        # the extremum of the local quadratic model, when it is a maximum of |x| nearby
        if v * gg < 0.0 and abs(dt) <= h and 0.0 <= tm + dt <= length:
            v += 0.5 * g * dt
        return abs(v) if np.isfinite(v) else 0.0
    return 0.0


@numba.njit(cache=True)
def _pole_rows(FT: Real, K: int, lam: NDArray[np.complex128], h: float) -> None:  # pragma: no cover
    """Rows ``2 (K + p)``, ``2 (K + p) + 1`` of `FT`: ``Re, -Im exp(lam[p] j h)`` for its
    columns j, advanced by one product per sample and restarted every `RESTART`."""
    for p in range(lam.size):
        z, step = 1.0 + 0.0j, np.exp(lam[p] * h)
        for j in range(FT.shape[1]):
            if j % RESTART == 0:
                z = np.exp(lam[p] * (j * h))
            FT[2 * (K + p), j], FT[2 * (K + p) + 1, j] = z.real, -z.imag
            z *= step


@numba.njit(cache=True)
def _top(X: Real) -> float:  # pragma: no cover - compiled
    """``max |X|`` (0 for no samples)."""
    top = 0.0
    for w in range(X.shape[0]):
        for j in range(X.shape[1]):
            top = max(top, abs(X[w, j]))
    return top


@numba.njit(cache=True)
def _sample(
    Z: NDArray[np.complex128],
    FT: Real,
    qd: NDArray[np.int64],
    t0: NDArray[np.floating],
    h: float,
    ZT: Real,
    X: Real,
) -> None:  # pragma: no cover - compiled
    """``X[w, j] = Re(Z[w] . (t**qd) exp(. j h))`` for the rows w of `Z`: each window's
    samples from its start coefficients `Z` (terms of the shared basis, then poles), `FT` as
    built by `search`, `t0` the windows' start times (s), for the powers ``t**qd`` of the
    basis. `ZT` is work space; both have at least as many rows as `Z`."""
    kw, R = Z.shape[0], 2 * Z.shape[1]
    for w in range(kw):
        for r in range(Z.shape[1]):
            ZT[w, 2 * r], ZT[w, 2 * r + 1] = Z[w, r].real, Z[w, r].imag
    K = qd.size
    if K == 0 or qd.max() == 0:
        np.dot(ZT[:kw], FT, X[:kw])
        return
    X[:kw] = 0.0  # t**q exp(s t) does not shift by a factor
    for w in range(kw):
        for j in range(FT.shape[1]):
            t = t0[w] + j * h
            for r in range(R):
                q = qd[r // 2] if r < 2 * K else 0
                X[w, j] += t**q * ZT[w, r] * FT[r, j]


@numba.njit(
    types.void(COARSE_T, MARGINS_T, GRIDS_T, BASIS_T, DESIGNS_T, STEPS_T, types.float64[::1]),
    cache=True,
)  # fmt: skip
def search(
    coarse: Coarse,
    bounds: Margins,
    grids: Grids,
    basis: Basis,
    designs: Designs,
    steps: Steps,
    out: Real,
) -> None:  # pragma: no cover - compiled; run by every batched evaluation
    """Fine search per design: ``out[n] = max |x_n|``.

    Design n's history is ``Re(pc[n] . t**qd exp(s t) + hc[n] . exp(lam[n] t))`` (`designs`,
    `basis`), its derivatives' coefficients on the shared basis are `d1`, `d2`. The coarse
    samples' magnitudes `ax` (count, n) on step `h_c` (``grids.E`` holds ``exp(s i h_c)``)
    cover the terms they resolve, `blocks` and `best` their maxima by `BLOCK` and over all;
    an interval whose larger end sample plus ``bounds.coarse`` stays below `best` cannot hold
    the peak (`margins` counts the unsampled terms twice). The others are sampled on step
    `h_m` (``grids.M`` holds ``exp(s j h_m)`` across one coarse interval; no rows: no medium
    level), those of their medium intervals that may still hold it (``bounds.medium``) on
    step `h_f` (``grids.F`` across one medium interval), all terms. Every local maximum of
    the fine samples within ``bounds.fine`` of the best is refined on the exact derivatives
    (`_refine`, on the lattice ``grids.G``).
    """
    ax, blocks, best = coarse
    margin, medium_margin, fine_margin = bounds
    E, M, F, G = grids
    s, qd = basis
    pc, hc, lam = designs.pc, designs.hc, designs.lam
    h_c, h_m, h_f, length = steps
    n = ax.shape[1]
    K, P = s.size, hc.shape[1]
    # Re(F . z) = [Re F, -Im F] . [Re z, Im z]: the shared basis' rows, then each design's
    # poles, against each window's coefficients at its start
    FT = np.empty((2 * (K + P), F.shape[0]))
    FT[0 : 2 * K : 2], FT[1 : 2 * K : 2] = F.real.T, -F.imag.T
    MT = np.empty((2 * (K + P), M.shape[0]))
    MT[0 : 2 * K : 2], MT[1 : 2 * K : 2] = M.real.T, -M.imag.T
    per, pm = F.shape[0], M.shape[0]
    starts, offsets = reaching(ax, blocks, best, margin)
    # work space, for the most windows of any design: coarse ones (a), medium ones (b)
    ca = max(1, np.diff(offsets).max())
    cb = ca * max(pm - 1, 1)
    Za, Ewa, t0a = (
        np.empty((ca, K + P), np.complex128),
        np.empty((ca, K), np.complex128),
        np.empty(ca),
    )
    Zb, Ewb, t0b = (
        np.empty((cb, K + P), np.complex128),
        np.empty((cb, K), np.complex128),
        np.empty(cb),
    )
    atb = np.empty(cb, np.int64)
    ZT, Xm, X = (
        np.empty((max(ca, cb), 2 * (K + P))),
        np.empty((ca, pm)),
        np.empty((max(ca, cb), per)),
    )
    base = np.empty(K, np.complex128)
    for d in range(n):
        if not np.isfinite(best[d]):
            out[d] = best[d]
            continue
        at = starts[offsets[d] : offsets[d + 1]]  # intervals on the current level's grid
        kw = at.size
        Z, Ew, t0 = Za[:kw], Ewa[:kw], t0a[:kw]  # exp(s t0) at each window's start t0
        for w in range(kw):
            t0[w] = at[w] * h_c
            for k in range(K):
                Ew[w, k] = E[at[w], k]
                Z[w, k] = pc[d, k] * Ew[w, k]
            for p in range(P):
                Z[w, K + p] = hc[d, p] * np.exp(lam[d, p] * t0[w])
        if pm > 0:  # the medium level: keep its intervals that may hold the peak
            _pole_rows(MT, K, lam[d], h_m)
            _sample(Z, MT, qd, t0, h_m, ZT, Xm)
            top = _top(Xm[:kw])
            keep = 0
            for w in range(kw):
                for j in range(pm - 1):
                    if not max(abs(Xm[w, j]), abs(Xm[w, j + 1])) + medium_margin[d] < top:
                        atb[keep], t0b[keep] = at[w] * (pm - 1) + j, t0[w] + j * h_m
                        for k in range(K):
                            Ewb[keep, k] = Ew[w, k] * M[j, k]
                            Zb[keep, k] = Z[w, k] * M[j, k]
                        for p in range(P):
                            Zb[keep, K + p] = hc[d, p] * np.exp(lam[d, p] * t0b[keep])
                        keep += 1
            kw = keep
            at, t0, Z, Ew = atb[:kw], t0b[:kw], Zb[:kw], Ewb[:kw]
        _pole_rows(FT, K, lam[d], h_f)
        _sample(Z, FT, qd, t0, h_f, ZT, X)
        top = _top(X[:kw])
        # refine every local maximum of the samples that may hold the peak: within the fine
        # margin of the best sample
        val = top
        for w in range(kw):
            for j in range(per):
                x0 = X[w, j]
                if abs(x0) + fine_margin[d] < top:
                    continue
                # its neighbours (adjacent windows share their end samples)
                xm = xp = np.nan
                if j > 0:
                    xm = X[w, j - 1]
                elif w > 0 and at[w - 1] == at[w] - 1:
                    xm = X[w - 1, per - 2]
                if j < per - 1:
                    xp = X[w, j + 1]
                elif w < kw - 1 and at[w + 1] == at[w] + 1:
                    xp = X[w + 1, 1]
                if abs(xm) > abs(x0) or abs(xp) > abs(x0):
                    continue
                for k in range(K):
                    base[k] = Ew[w, k] * F[j, k]
                t = t0[w] + j * h_f
                val = max(
                    val,
                    _refine(t, base, G, x0, xm, xp, h_f, length, qd, designs, d),
                )
        out[d] = val


@numba.njit("f8(f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[::1])", cache=True)
def cut_rate(
    amp_p: Real, rate_p: Real, amp_h: Real, rate_h: Real, limit: Real
) -> float:  # pragma: no cover - compiled
    """`solver.peaks.cut_rate`'s rule over many designs at once: the lowest rate (1/s) above
    which the amplitudes of each design's terms sum to at most its `limit`, the highest over
    the designs; shared terms `amp_p` (n, K) at rates `rate_p` (K,), and each design's own,
    `amp_h` at `rate_h` (n, P), merged rather than sorted per design."""
    down = np.argsort(-rate_p)
    n, P = amp_h.shape
    cut = 0.0
    own = np.empty(P, np.int64)
    for d in range(n):
        for j in range(P):  # this design's poles, the fastest first (insertion)
            own[j] = j
            v = j
            while v > 0 and rate_h[d, own[v - 1]] < rate_h[d, j]:
                own[v], v = own[v - 1], v - 1
            own[v] = j
        acc, i, j = 0.0, 0, 0
        while i < down.size or j < P:  # all terms, the fastest first, until the sum exceeds
            if j == P or (i < down.size and rate_p[down[i]] >= rate_h[d, own[j]]):
                acc += amp_p[d, down[i]]
                rate = rate_p[down[i]]
                i += 1
            else:
                acc += amp_h[d, own[j]]
                rate = rate_h[d, own[j]]
                j += 1
            if rate <= cut:  # this design cannot raise the cut
                break
            if not acc <= limit[d]:
                cut = rate
                break
    return cut
