"""`batch_peaks`: the peaks of one subsystem for many absorber designs at once.

Under one-way coupling the base motion Y(t) of a subsystem does not depend on its absorber:
it is computed once as an exponential sum, and the response of every design follows from the
design's 4 x 4 eigen-decomposition. The work is in three private modules:

- `solver._batch_poles`: every design's poles and modes (the quartic of `solver.dva`);
- `solver._batch_particular`: what each base-motion segment gives every design alike, and
  each design's particular response;
- `solver._batch_search`: the peak search. On a common coarse grid the shared exponents'
  part of a chunk of designs is one real matrix product; kernels add each design's poles and,
  level by level (coarse, medium when the fine step is much shorter, fine), keep the
  intervals whose bound reaches the best sample; every local maximum of the fine samples that
  may be the peak is refined on the exact derivatives.

Under ``moving_mass`` (no closed form) the beam is collocated once and its base motion kept
step by step; each design's subsystem answers it exactly (`solver._batch_stepped`).

No design's true peak is left out by a bound; the refinement's quadratic model leaves about
1e-9 (the benchmark's designs agree with the full-accuracy `solver.simulate` peaks to about
1e-9; the tests hold them to 1e-4, and to 1e-7 on continuous and clamped beams). The kernels
compile when first imported after an install and are cached beside their modules."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from solver import closed_form, collocation
from solver._batch_particular import Segment, particular
from solver._batch_poles import matrices, modes
from solver._batch_search import (
    BLOCK,
    Basis,
    Coarse,
    Designs,
    Grids,
    Margins,
    Steps,
    add_poles_abs,
    cut_rate,
    margins,
    search,
)
from solver._batch_stepped import CHANNELS, stepped_peaks
from solver.errors import SolverError
from solver.expsum import MAX_CONDITION, Real, exp_grid, re_matmul, reach
from solver.models import QUANTITIES, Absorber, Coupling, Quantity, Scenario
from solver.peaks import segment_peaks
from solver.tolerances import (
    BATCH_COARSE_SAMPLES_PER_PERIOD,
    BATCH_MAX_GRID,
    FINE_TAIL,
    SAMPLES_PER_PERIOD,
    TAIL,
    samples,
)

#: Fine steps per coarse interval above which a medium level prunes the intervals first.
MEDIUM_ABOVE = 24
#: Lattice points per fine step where the refinement evaluates the exact derivatives.
LATTICE = 128
#: Designs evaluated together (bounds memory).
CHUNK = 256
#: Largest number of designs per call.
MAX_DESIGNS = 1_000_000

#: Exponential grids shared by the quantities of one chunk and segment.
Cached = tuple[NDArray[np.complex128], ...]


def batch_peaks(
    scenario: Scenario,
    designs: NDArray[np.floating],
    subsystem: int = 0,
    *,
    quantities: Iterable[Quantity] | None = None,
) -> Mapping[str, Real]:
    """Peaks of subsystem `subsystem` for every absorber design.

    Parameters
    ----------
    scenario : Scenario
        The scenario; its own absorber on that subsystem is replaced by each design.
    designs : array_like, shape (n, 3)
        (n, 3) absorber mass (kg), stiffness (N/m), damping (N s/m).
    subsystem : int
        Index of the subsystem carrying the absorber.
    quantities : iterable of str, optional
        Names from `solver.models.QUANTITIES` to compute (default: all).

    Returns
    -------
    Mapping from quantity name to an (n,) array of peak values ``max |x(t)|``.
    """
    d = np.asarray(designs, float)
    if d.ndim != 2 or d.shape[1] != 3:
        raise SolverError(f"`designs` must have shape (n, 3), got {d.shape}")
    if d.shape[0] > MAX_DESIGNS:
        raise SolverError(f"`designs` holds {d.shape[0]} rows; at most {MAX_DESIGNS} per call")
    if not np.isfinite(d).all() or (d[:, :2] <= 0).any() or (d[:, 2] < 0).any():
        raise SolverError("`designs`: mass and stiffness must be finite and > 0, damping >= 0")
    if not 0 <= subsystem < len(scenario.subsystems):
        raise SolverError(f"`subsystem` must index one of {len(scenario.subsystems)} subsystems")
    if scenario.subsystems[subsystem].absorbers is not None:
        raise SolverError(
            f"`subsystem`: subsystem {subsystem} carries several absorbers; the batch puts "
            "each design in place of a subsystem's one absorber"
        )
    names = list(QUANTITIES if quantities is None else quantities)
    unknown = set(names) - set(QUANTITIES)
    if unknown:
        raise SolverError(f"`quantities`: unknown {sorted(unknown)}; choose from {QUANTITIES}")
    from solver.front import resolve_modes  # (the front imports this module's neighbours)

    scenario = resolve_modes(scenario)
    if scenario.coupling == Coupling.two_way:
        return _one_by_one(scenario, d, subsystem, names)
    if not closed_form.applies(scenario):
        return _stepped(scenario, d, subsystem, names)
    bases = closed_form.base_motions(scenario, subsystem)
    y_peak = 0.0
    if "beam_deflection" in names:
        y_peak = max(float(segment_peaks(y, length)[0][0]) for _, length, y in bases)
    out, dynamic, eig, bad = _prepare(scenario, d, subsystem, names, y_peak)
    if not dynamic:
        return out
    lam, V, Vinv = eig
    sub = scenario.subsystems[subsystem]
    segments = [
        Segment.of(y, length, sub.mass, sub.stiffness, sub.damping) for _, length, y in bases
    ]
    # chunks of similar absorber frequency share grids that suit them; designs with a real
    # pole pair (one more term once conjugates are folded) apart from the others
    good = np.flatnonzero(~bad)
    terms = (lam[good].imag >= 0).sum(axis=1)
    order = good[np.lexsort((d[good, 1] / d[good, 0], terms))]
    for i in range(0, order.size, CHUNK):
        rows = order[i : i + CHUNK]
        res = _chunk(lam[rows], V[rows], Vinv[rows], segments, dynamic)
        for k in dynamic:
            out[k][rows] = res[k]
    return out


def _prepare(
    scn: Scenario, d: Real, j: int, names: list[str], y_peak: float
) -> tuple[dict[str, Real], list[str], tuple[NDArray[np.complex128], ...], NDArray[np.bool_]]:
    """What both batch paths share: the output arrays with the design-independent
    `beam_deflection` (peak `y_peak`) filled, the quantities left, every design's modes, and
    the designs whose state matrix is (nearly) defective, already simulated one by one."""
    out = {k: np.zeros(d.shape[0]) for k in names}
    if "beam_deflection" in names:
        out["beam_deflection"][:] = y_peak
    dynamic = [k for k in names if k != "beam_deflection"]
    if not dynamic:
        return out, dynamic, (), np.zeros(d.shape[0], bool)
    sub = scn.subsystems[j]
    lam, V, Vinv, cond = modes(sub.mass, sub.stiffness, sub.damping, d)
    bad = ~(cond <= MAX_CONDITION)
    if bad.any():
        slow = _one_by_one(scn, d[bad], j, dynamic)
        for k in dynamic:
            out[k][bad] = slow[k]
    return out, dynamic, (lam, V, Vinv), bad


def _stepped(scn: Scenario, d: Real, j: int, names: list[str]) -> dict[str, Real]:
    """Moving mass: the beam once by collocation (its base motion step by step), then every
    design's subsystem exactly on it (`solver._batch_stepped`)."""
    _, y_peak = collocation.base_trace(scn, j)
    out, dynamic, eig, bad = _prepare(scn, d, j, names, y_peak)
    if not dynamic:
        return out
    lam, V, Vinv = eig
    sub = scn.subsystems[j]
    # a design's base motion resolves its fastest oscillation: designs of one level share a trace
    rates = np.abs(lam.imag).max(axis=1)
    levels = collocation.trace_levels(scn, rates)
    for level in np.unique(levels[~bad]):
        rows = np.flatnonzero(~bad & (levels == level))
        trace, _ = collocation.base_trace(scn, j, float(rates[rows].max()))
        A = matrices(sub.mass, sub.stiffness, sub.damping, d[rows])
        res, _ = stepped_peaks(A, lam[rows], V[rows], Vinv[rows], trace)
        for k in dynamic:
            out[k][rows] = res[:, CHANNELS.index(k)]
    return out


def _one_by_one(scn: Scenario, d: Real, j: int, names: list[str]) -> dict[str, Real]:
    """Fallback for two-way coupling and (nearly) defective designs: one simulation each."""
    from solver.front import simulate

    out = {k: np.zeros(d.shape[0]) for k in names}
    for r, (m, k, c) in enumerate(d):
        res = simulate(scn.with_absorber(j, Absorber(mass=m, stiffness=k, damping=c)))
        for name in names:
            out[name][r] = getattr(res.subsystems[j].peaks, name).value
    return out


#: Each quantity's weights on the state (X, X', Xa, Xa'); acceleration: the velocity's derivative.
_OUTPUTS = {
    "displacement": np.array([1.0, 0, 0, 0]),
    "relative_displacement": np.array([1.0, 0, 0, 0]),
    "velocity": np.array([0.0, 1, 0, 0]),
    "acceleration": np.array([0.0, 1, 0, 0]),
    "absorber_stroke": np.array([-1.0, 0, 1, 0]),
}


def _chunk(
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    segments: list[Segment],
    names: list[str],
) -> dict[str, Real]:
    """Peaks of `names` for designs whose state matrices have poles `lam` (n, 4),
    eigenvectors `V` (n, 4, 4) and their inverses `Vinv`, over the base motion's `segments`."""
    n = lam.shape[0]
    x0 = np.zeros((n, 4))
    best = {k: np.zeros(n) for k in names}
    for seg in segments:
        length, parent, qd = seg.length, seg.parent, seg.qd
        states = np.empty((4, n, qd.size), complex)  # particular state coefficients
        particular(V, Vinv, lam, seg.s_in, seg.g, parent, seg.power, seg.fact, length, states)
        P = states.transpose(1, 0, 2)  # (n, 4, K')
        h = np.einsum("nij,nj->ni", Vinv, x0 - P[:, :, qd == 0].sum(axis=2).real)
        H = V * h[:, None, :]  # homogeneous: state i, pole j
        # one pole of each conjugate pair, doubled: the homogeneous part is real
        weight = np.where(lam.imag > 0, 2.0, np.where(lam.imag == 0, 1.0, 0.0))
        take = np.argsort(-weight, axis=1, kind="stable")[:, : int((weight > 0).sum(axis=1).max())]
        lam_f = np.take_along_axis(lam, take, axis=1)
        H_f = np.take_along_axis(H * weight[:, None, :], take[:, None, :], axis=2)
        states_h = H_f.transpose(1, 0, 2).copy()
        grids: dict[tuple[str, float, int], Cached] = {}
        for name in names:
            pc = _combine(_OUTPUTS[name], states)
            if name == "relative_displacement":
                pc -= seg.y_pairs[None, :]
            hist = _Histories(pc, _combine(_OUTPUTS[name], states_h), seg.s, qd, lam_f, seg.up)
            if name == "acceleration":
                hist = hist.derivative()
            best[name] = np.maximum(best[name], _channel_peaks(hist, length, grids))
        # state at the end of the segment, for the next one
        end_p = np.exp(seg.s * length) * np.power(length, qd)
        x0 = (P @ end_p).real + np.einsum("nij,nj->ni", H, np.exp(lam * length)).real
    return best


@dataclass(frozen=True)
class _Histories:
    """One history per design: ``Re(pc . t**qd exp(s t) + hc . exp(lam t))``.

    `pc` (n, K) are coefficients on the basis ``(s, qd)`` shared by all designs; `hc` and `lam`
    (n, J) are each design's homogeneous coefficients and poles; on the shared basis the
    derivative's coefficients are ``coef'_i = s_i coef_i + up_i coef_(i+1)``.
    """

    pc: NDArray[np.complex128]
    hc: NDArray[np.complex128]
    s: NDArray[np.complex128]
    qd: NDArray[np.int64]
    lam: NDArray[np.complex128]
    up: Real

    def derivative(self) -> _Histories:
        """Time derivatives, exact."""
        pc = self.pc * self.s
        if self.up.any():
            pc[:, :-1] += self.pc[:, 1:] * self.up[:-1]
        return replace(self, pc=pc, hc=self.hc * self.lam)


def _combine(w: Real, states: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``sum_i w[i] states[i]``: one output of the states (4, n, ...), a new array."""
    (i, *rest) = np.flatnonzero(w)
    out = states[i] * w[i] if w[i] != 1.0 else states[i].copy()
    for j in rest:
        out += w[j] * states[j]
    return out


def _channel_peaks(
    hist: _Histories, length: float, grids: dict[tuple[str, float, int], Cached]
) -> Real:
    """Per design, ``max |x|`` of `hist` on ``[0, length]`` (s).

    A coarse grid resolves the terms below a cut rate; the rest is bounded by the sum of its
    amplitudes. `search` samples finely the coarse intervals whose upper bound reaches the
    best coarse sample (through a medium level when the fine step is much shorter) and
    refines the best fine samples on the exact derivatives. `grids` keeps the exponential grids
    by (kind, step, count): the quantities of one segment share exponents, so each grid is
    built once.
    """
    pc, hc, s, qd, lam = hist.pc, hist.hc, hist.s, hist.qd, hist.lam
    rate_p = np.abs(s) + qd / length
    amp_p = np.abs(pc) * reach(s, qd, length)[None, :]
    amp_h = np.abs(hc)
    rate_h = np.abs(lam)
    total = amp_p.sum(axis=1) + amp_h.sum(axis=1)
    cut = cut_rate(amp_p, rate_p, amp_h, rate_h, TAIL * total)
    count = samples(length, cut, BATCH_COARSE_SAMPLES_PER_PERIOD, BATCH_MAX_GRID)
    h_c = length / (count - 1)
    # the coarse samples leave out the shared terms that `margins` bounds by their amplitude
    # (rate h >= 4): |x| differs from the samples' by at most their sum, `drop`
    low = rate_p * h_c < 4.0
    if ("coarse", h_c, count) not in grids:
        E = exp_grid(s, h_c, count)
        powered = E * np.power.outer(h_c * np.arange(count), qd) if qd.any() else E
        grids["coarse", h_c, count] = E, powered[:, low]
    E, Ep = grids["coarse", h_c, count]  # (count, K): exp(s t); t**qd exp(s t) of the low terms
    ax = re_matmul(Ep, pc[:, low])  # (count, n): the shared basis' part; then |x|, with poles
    best = np.empty(ax.shape[1])
    blocks = np.empty((-(-count // BLOCK), ax.shape[1]))
    add_poles_abs(ax, hc, lam, h_c, blocks, best)
    drop = (amp_p * ~low).sum(axis=1)
    # the fine step resolves all terms but a negligible tail (against a lower bound of the
    # peak); many fine samples per coarse interval: through a medium level, about the square
    # root as many per interval
    floor = np.maximum(best - drop, 0.0)
    fine = cut_rate(amp_p, np.abs(s.imag), amp_h, np.abs(lam.imag), FINE_TAIL * floor)
    steps = samples(h_c, fine, SAMPLES_PER_PERIOD, BATCH_MAX_GRID) - 1
    medium = round(np.sqrt(steps)) if steps > MEDIUM_ABOVE else 1
    per = int(np.ceil(steps / medium)) + 1
    h_m = h_c / medium
    h_f = h_m / (per - 1)
    M = _grid(grids, s, h_m, medium + 1) if medium > 1 else np.empty((0, s.size), complex)
    F = _grid(grids, s, h_f, per)
    d1 = hist.derivative()
    d2 = d1.derivative()
    out = np.empty(pc.shape[0])
    margin, margin_m, margin_f = margins(amp_p, rate_p, amp_h, rate_h, np.array([h_c, h_m, h_f]))
    G = _lattice(grids, s, h_f)
    search(
        Coarse(ax, blocks, best),
        Margins(margin, margin_m, margin_f),
        Grids(E, M, F, G),
        Basis(s, qd),
        Designs(pc, d1.pc, d2.pc, hc, lam),
        Steps(h_c, h_m, h_f, length),
        out,
    )
    return out


def _grid(
    grids: dict[tuple[str, float, int], Cached], s: NDArray[np.complex128], h: float, count: int
) -> NDArray[np.complex128]:
    """``exp(s j h)`` for j < `count`, built once per chunk and segment."""
    if ("fine", h, count) not in grids:
        grids["fine", h, count] = (exp_grid(s, h, count),)
    return grids["fine", h, count][0]


def _lattice(
    grids: dict[tuple[str, float, int], Cached], s: NDArray[np.complex128], h: float
) -> NDArray[np.complex128]:
    """``exp(s m h / LATTICE)`` for ``|m| <= LATTICE``: where `_refine` evaluates."""
    if ("lattice", h, LATTICE) not in grids:
        step = h / LATTICE
        grids["lattice", h, LATTICE] = (exp_grid(s, step, 2 * LATTICE + 1) * np.exp(-s * h),)
    return grids["lattice", h, LATTICE][0]
