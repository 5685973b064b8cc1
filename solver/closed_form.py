"""The fast path: exact exponential-sum histories, segment by segment.

Between events (a load entering, crossing a support or leaving) the beam modes and the
subsystems form a linear time-invariant system driven by the mode shapes under the loads,
exponentials in time (`solver.modes.Modes.along`: ``sin(m pi v t / l)`` on one pinned span),
so every history is an `ExpSum`. One-way coupling is solved as a cascade (beam, then each
subsystem on its base motion); two-way coupling with fixed subsystems as one system of beam
modes and subsystems. Consecutive intervals with the same loads on the beam (the spans or an
imported model's elements, crossed one after another) form a `Run`, solved at once.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numba
import numpy as np
from numpy.typing import NDArray

from solver.channels import PER_SUBSYSTEM
from solver.errors import SolverError
from solver.expsum import (
    Complex,
    Eigen,
    ExpSum,
    Real,
    ResonanceError,
    concat,
    respond_run,
    union,
)
from solver.flexibility import Influence, flexibility, influence
from solver.models import Coupling, LoadModel, Scenario
from solver.system import (
    SubsystemMatrices,
    beam_absorber_matrices,
    events,
    inertia_ratio,
    mode_shapes,
    modes_of,
    subsystem_matrices,
)


def applies(scn: Scenario) -> bool:
    """Whether the closed form covers `scn` (else the time-integration path is used)."""
    if scn.load_model == LoadModel.moving_mass:
        return False
    riding = any(s.on_load is not None for s in scn.subsystems)
    return not (scn.coupling == Coupling.two_way and riding)


@dataclass(frozen=True)
class Segment:
    """Histories between two events.

    `outputs` holds the output channels of `solver.channels`, functions of ``t - start``.
    """

    start: float
    length: float
    outputs: ExpSum


def segments(scn: Scenario, mats: Sequence[SubsystemMatrices] | None = None) -> list[Segment]:
    """Closed-form histories of `scn` over its window, one `Segment` per event interval.

    Parameters
    ----------
    scn : Scenario
        A scenario for which `applies` is true.
    mats : sequence of SubsystemMatrices, optional
        Per subsystem, its state matrices (default: built from `scn`).
    """
    if not applies(scn):
        raise SolverError("`scn`: the closed form does not cover moving_mass or two-way riding")
    if mats is None:
        mats = [subsystem_matrices(s) for s in scn.subsystems]
    tmds = [beam_absorber_matrices(a) for a in scn.beam_absorbers]
    two_way = scn.coupling == Coupling.two_way and bool(scn.subsystems)
    z_core = _core_state(scn, tmds)  # the beam modes and the beam absorbers
    z_subs = [np.zeros(m.size) for m in mats]
    step = coupled if two_way else cascade
    res = residual(scn)

    def solve(run: Run, state: tuple[Real, list[Real]]) -> tuple[ExpSum, tuple[Real, list[Real]]]:
        outputs, z_core, z_subs = step(scn, mats, tmds, run, *state, res)
        return outputs, (z_core, z_subs)

    return [
        Segment(t0, h, outputs.take(i))
        for part, outputs in solved(scn, res, solve, (z_core, z_subs))
        for i, t0, h in part.intervals()
    ]


State = TypeVar("State")
Result = TypeVar("Result")


def solved(
    scn: Scenario,
    res: Residual | None,
    solve: Callable[[Run, State], tuple[Result, State]],
    state: State,
) -> Iterator[tuple[Run, Result]]:
    """Each `Run` of `scn` (`res`: the static correction) with `solve(run, state)`'s result, in
    time order, from `state` at the start, each run from the state the one before ends in
    (`solve` returns it); a run where an input meets a pole (`ResonanceError`) is solved
    interval by interval."""
    for run in runs(scn, res):
        try:
            parts = [(run, *solve(run, state))]
        except ResonanceError:
            parts = []
            for one in run.split():
                parts.append((one, *solve(one, state)))
                state = parts[-1][2]
        for part, result, _ in parts:
            yield part, result
        state = parts[-1][2]


@dataclass(frozen=True)
class Run:
    """Consecutive event intervals with the same loads on the beam: one system whose inputs
    share their terms (`solver.modes.ModeSet.along` gives every piece of a beam the same
    exponents and degrees at one speed), solved at once (stacked `ExpSum` coefficients, one
    block per interval).

    `starts` and `lengths` (s) are the intervals', shape (S,).
    """

    active: list[int]
    starts: Real
    lengths: Real

    @staticmethod
    def one(active: list[int], t0: float, length: float) -> Run:
        """A run of the single interval from `t0` of `length` (s)."""
        return Run(active, np.array([t0]), np.array([length]))

    def intervals(self) -> list[tuple[int, float, float]]:
        """Each interval's index in the run, start and length (s)."""
        return [
            (i, float(t0), float(h))
            for i, (t0, h) in enumerate(zip(self.starts, self.lengths, strict=True))
        ]

    def split(self) -> list[Run]:
        """Each interval as a run of its own."""
        return [Run.one(self.active, t0, h) for _, t0, h in self.intervals()]


def runs(scn: Scenario, res: Residual | None = None) -> list[Run]:
    """The scenario's event intervals (`_events`) grouped into `Run` s."""
    t = _events(scn, res)
    t0, lengths = t[:-1], np.diff(t)
    t0, lengths = t0[lengths > 0.0], lengths[lengths > 0.0]
    middle = t0 + 0.5 * lengths
    on = np.empty((t0.size, len(scn.axles)), bool)  # per interval, the loads on the beam
    for i, ld in enumerate(scn.axles):
        on[:, i] = (ld.entry_time <= middle) & (
            middle <= ld.entry_time + scn.beam.length / ld.speed
        )
    new = np.ones(t0.size, bool)
    new[1:] = (on[1:] != on[:-1]).any(axis=1)
    edges = [*np.flatnonzero(new).tolist(), t0.size]
    return [
        Run(np.flatnonzero(on[a]).tolist(), t0[a:b], lengths[a:b])
        for a, b in itertools.pairwise(edges)
    ]


@dataclass(frozen=True)
class Residual:
    """The static correction of a scenario: the residual flexibility of the modes left out
    (`solver.flexibility`) at every point where the solver uses the beam's deflection.

    `points` are the midspan, the stations, the fixed subsystems' mounts and the beam
    absorbers, in that order; `lines` their influence lines; `modal` the kept modes' part
    ``phi_m(x_p) / (M_m omega_m^2)`` (P, n), m/N per unit shape; `flex` ``R(x_p, x_q)`` (P, P),
    m/N.
    """

    points: tuple[float, ...]
    lines: tuple[Influence, ...]
    modal: Real
    flex: Real

    def index(self, x: float) -> int:
        """The index of point `x` (m) in `points`."""
        return self.points.index(x)

    def loads(self, scn: Scenario, run: Run) -> ExpSum:
        """``g_p = sum_i P_i R(x_p, xi_i(t))``: the deflection the modes left out add at each
        point under the loads on the beam (forces ``M_i g``) over the intervals of `run`."""
        count = len(self.points)
        modes = modes_of(scn)
        s, q, a = [], [], []
        for i in run.active:
            ld = scn.axles[i]
            force = ld.mass * scn.gravity
            x0, v, span = _travel(scn, i, run)
            exps, degree, coef, mode = modes.along(x0, v, span)
            s.append(exps)
            q.append(degree)
            a.append(-force * self.modal[:, mode][None] * coef[:, None, :])  # (S, P, K)
            middle = x0 + 0.5 * v * run.lengths
            poly = np.stack([ln.along(x0, v, ln.piece(middle)) for ln in self.lines], axis=1)
            s.append(np.zeros(4, complex))
            q.append(np.arange(4))
            a.append(force * poly.astype(complex))  # (S, P, 4)
        if not s:
            return ExpSum.zero(count)
        return ExpSum(np.concatenate(s), np.concatenate(q), np.concatenate(a, axis=-1)).merged()


def residual(scn: Scenario) -> Residual | None:
    """The scenario's `Residual` when it asks for the static correction (kept), else None."""
    if not scn.static_correction:
        return None
    points = tuple(
        dict.fromkeys(
            [
                scn.beam.midspan,
                *scn.stations,
                *(s.mount for s in scn.subsystems if s.mount is not None),
                *(a.position for a in scn.beam_absorbers),
            ]
        )
    )
    modes = modes_of(scn)
    key = (id(modes), points)
    hit = scn._cache.get("residual")
    if hit is not None and hit[0] == key and hit[1] is modes:
        return hit[2]
    xs = np.array(points)
    phi = modes.at(points)  # (n, P)
    modal = (phi / (modes.mass * modes.omega**2)[:, None]).T
    lines = tuple(influence(scn.beam, x) for x in points)
    res = Residual(points, lines, modal, flexibility(lines, xs) - modal @ phi)
    scn._cache["residual"] = (key, modes, res)
    return res


def _events(scn: Scenario, res: Residual | None) -> Real:
    """`events`, and with the static correction the times a load passes one of its points
    (where an influence line changes its cubic)."""
    t = events(scn)
    if res is None:
        return t
    extra = [ld.entry_time + x / ld.speed for ld in scn.axles for x in res.points]
    return np.array(sorted({*t.tolist(), *(min(max(x, 0.0), scn.window) for x in extra)}))


def _beam_forcing(scn: Scenario, run: Run) -> ExpSum:
    """Modal forcing on the beam state ``[q_1, q_1', q_2, ...]`` before division by 1 + R,
    over the intervals of `run`."""
    n = scn.mode_count
    modes = modes_of(scn)
    scale = scn.gravity / modes.mass
    s, q, a, rows = [], [], [], []
    for i in run.active:
        ld = scn.axles[i]
        exps, degree, coef, mode = modes.along(*_travel(scn, i, run))
        s.append(exps)
        q.append(degree)
        a.append(scale[mode] * ld.mass * coef)
        rows.append(2 * mode + 1)
    if not s:
        return ExpSum.zero(2 * n)
    # the terms of equal exponent and degree (every mode's, every load's) share a column
    exps, degree, column = union(np.concatenate(s), np.concatenate(q))
    out = np.zeros((run.lengths.size, 2 * n, exps.size), complex)
    np.add.at(out.transpose(1, 2, 0), (np.concatenate(rows), column), np.concatenate(a, axis=1).T)
    return ExpSum(exps, degree, out)


def _travel(scn: Scenario, i: int, run: Run) -> tuple[Real, float, NDArray[np.int64]]:
    """Load i's position at each interval's start (m), its speed (m/s) and the piece it
    crosses on each (found at the interval's middle, so that a start a rounding short of a
    support counts)."""
    ld = scn.axles[i]
    x0 = ld.speed * (run.starts - ld.entry_time)
    return x0, ld.speed, modes_of(scn).span(x0 + 0.5 * ld.speed * run.lengths)


def _beam_eigen(omega: Real, zeta: Real, ratio: Real) -> Eigen:
    """Closed-form decomposition of uncoupled modes ``(1+R) q'' + 2 zeta w q' + w^2 q``
    (per mode `omega` in rad/s, `zeta` and `ratio` R)."""
    cont = np.ascontiguousarray
    return Eigen(*_beam_eigen_parts(cont(omega, float), cont(zeta, float), cont(ratio, float)))


@numba.njit("Tuple((c16[::1], c16[:, ::1], c16[:, ::1]))(f8[::1], f8[::1], f8[::1])", cache=True)
def _beam_eigen_parts(
    omega: Real, zeta: Real, ratio: Real
) -> tuple[Complex, Complex, Complex]:  # pragma: no cover - compiled; run by every segment
    """Poles, eigenvectors and their inverse, 2 x 2 blocks ``[q_m, q_m']`` per mode."""
    n = omega.size
    lam = np.empty(2 * n, np.complex128)
    V = np.zeros((2 * n, 2 * n), np.complex128)
    Vinv = np.zeros((2 * n, 2 * n), np.complex128)
    for i in range(n):
        root = np.sqrt(1.0 + ratio[i] - zeta[i] ** 2)
        lp = omega[i] * (-zeta[i] + 1j * root) / (1.0 + ratio[i])
        lm = np.conj(lp)
        lam[2 * i], lam[2 * i + 1] = lp, lm
        V[2 * i, 2 * i] = V[2 * i, 2 * i + 1] = 1.0
        V[2 * i + 1, 2 * i], V[2 * i + 1, 2 * i + 1] = lp, lm
        d = 1.0 / (lm - lp)
        Vinv[2 * i, 2 * i], Vinv[2 * i, 2 * i + 1] = lm * d, -d
        Vinv[2 * i + 1, 2 * i], Vinv[2 * i + 1, 2 * i + 1] = -lp * d, d
    return lam, V, Vinv


def _q_rows(n: int, total: int, offset: int = 0) -> Real:
    """Selection of the modal displacements q (n rows) out of a state of size `total`."""
    sel = np.zeros((n, total))
    sel[np.arange(n), offset + 2 * np.arange(n)] = 1.0
    return sel


def _subsystem_outputs(x: ExpSum, y: ExpSum, mats: SubsystemMatrices) -> ExpSum:
    """The `PER_SUBSYSTEM` output channels from the subsystem state `x` and base motion `y`."""
    k = mats.size
    both = concat(x, y)  # channels: state (k), Y
    w = np.zeros((PER_SUBSYSTEM, k + 1))  # QUANTITIES order; acceleration: velocity's derivative
    w[0:2, :k] = mats.outputs[0:2]  # displacement, velocity
    w[3, 0], w[3, k] = 1.0, -1.0  # relative displacement
    w[4, :k] = mats.outputs[2]  # absorber stroke
    w[5, k] = 1.0  # beam deflection
    out = both.project(w)
    if not out.q.any():  # the derivative keeps the terms
        out.a[..., 2, :] = out.a[..., 1, :] * out.s
        return out
    acc = out.project(np.eye(PER_SUBSYSTEM)[1:2]).derivative()
    return concat(out.project(np.eye(PER_SUBSYSTEM)[[0, 1, 3, 4, 5]]), acc).project(
        np.eye(PER_SUBSYSTEM)[[0, 1, 5, 2, 3, 4]]
    )


def _stations(scn: Scenario, core: Core) -> list[ExpSum]:
    """Each station's deflection and acceleration (`solver.channels.STATION_QUANTITIES`) on
    a segment; the acceleration is the kept modes' (the static correction is quasi-static)."""
    if not scn.stations:
        return []
    phi = modes_of(scn).at(tuple(scn.stations)).T  # (S, n)
    deflection = core.deflections(scn.stations)
    acceleration = core.state.project(phi @ core.pv).derivative()
    both = concat(deflection, acceleration)
    order = np.arange(2 * len(scn.stations)).reshape(2, -1).T.ravel()  # interleaved
    return [both.project(np.eye(both.channels)[order])]


def _base_input(y: ExpSum, mats: SubsystemMatrices) -> ExpSum:
    """Subsystem forcing ``b_y Y + b_v Y'`` on its state channels."""
    if not y.q.any():
        a = y.a[..., 0:1, :]
        return ExpSum(y.s, y.q, mats.b_y[:, None] * a + mats.b_v[:, None] * (a * y.s))
    yy = concat(y, y.derivative())
    return yy.project(np.stack([mats.b_y, mats.b_v], axis=1))


def _riding_base(
    q: ExpSum, exps: Complex, degree: NDArray[np.int64], coef: Complex, mode: NDArray[np.int64]
) -> ExpSum:
    """``Y = sum_m q_m(t) phi_m(x(t))`` under a moving point, with ``phi_m(x(t)) =
    Re sum_r coef[r] t**degree[r] exp(exps[r] t)`` over terms r of mode ``mode[r]``
    (`ModeSet.along`, coefficients per interval (S, R)): ``Re u Re w = (Re(u w) + Re(u conj(w)))
    / 2``."""
    rows = q.a[..., mode, :]  # (S, R, K): the modal coordinate of each shape term
    s = np.concatenate([(q.s + exps[:, None]).ravel(), (q.s + np.conj(exps)[:, None]).ravel()])
    c = coef[..., None]
    flat = (*rows.shape[:-2], -1)
    a = np.concatenate(
        [(0.5 * rows * c).reshape(flat), (0.5 * rows * np.conj(c)).reshape(flat)], axis=-1
    )
    p = np.concatenate([(q.q[None, :] + degree[:, None]).ravel()] * 2)
    keep = (a != 0).reshape(-1, a.shape[-1]).any(axis=0)
    return ExpSum(s[keep], p[keep], a[..., None, keep]).merged()


@dataclass(frozen=True)
class Core:
    """One segment's beam modes and the mounts coupled to them, solved: the state history
    and how the beam's deflection is read from it.

    `state` is ``z`` (modal displacements and velocities at rows `pq` and `pv`, each mount's
    states from `offsets`), stacked over a run's intervals; `ext` is `state`, then with the
    static correction the loads' residual deflection g at every `Residual` point and its
    derivative; `weights` maps a point to the weights of `ext`'s channels giving the beam's
    deflection there (m); `ends` the state at each interval's end (S, n).
    """

    state: ExpSum
    ext: ExpSum
    pq: Real
    pv: Real
    offsets: list[int]
    weights: Callable[[float], Real]
    ends: Real

    def deflections(self, xs: Sequence[float]) -> ExpSum:
        """The beam's deflection at points `xs` (m), one channel each."""
        return self.ext.project(np.array([self.weights(x) for x in xs]))


def _beam(
    scn: Scenario, tmds: Sequence[SubsystemMatrices], run: Run, z_core: Real, res: Residual | None
) -> Core:
    """The beam modes and the beam absorbers (matrices `tmds`) over `run` from state
    `z_core`."""
    mounts = [(a.position, m) for a, m in zip(scn.beam_absorbers, tmds, strict=True)]
    return _system(scn, mounts, run, z_core, res)


def _plus(a: ExpSum, b: ExpSum) -> ExpSum:
    """The sum of two signals on the same channels."""
    if not b.s.size:
        return a
    stack = np.broadcast_shapes(a.a.shape[:-1], b.a.shape[:-1])
    both = [np.broadcast_to(x.a, (*stack, x.s.size)) for x in (a, b)]
    return ExpSum(
        np.concatenate([a.s, b.s]), np.concatenate([a.q, b.q]), np.concatenate(both, axis=-1)
    ).merged()


def _system(
    scn: Scenario,
    mounts: Sequence[tuple[float, SubsystemMatrices]],
    run: Run,
    z0: Real,
    res: Residual | None,
) -> Core:
    """The beam modes and the mounts coupled to them (position m, state matrices) as one
    system ``z' = F z + u`` over the intervals of `run`, solved from `z0`.

    A mount's force on the beam is ``F = K (X - Y) + C (X' - Y')`` (N, downward). With the
    static correction (`res`) its point's deflection is ``Y = Y_modes + g + R F`` (`Residual`:
    the loads' residual g, the mounts' residual flexibility R), so ``F = (I + K R)^-1 (K (X -
    Y_modes - g) + C (X' - Y_modes' - g'))``: the residual's own rate ``R F'`` is left out of
    ``Y'``, a pole at ``(1 + K R) / (C R)``, far above every kept mode (the correction is
    quasi-static). Without mounts the modes are uncoupled and decomposed in closed form."""
    n = scn.mode_count
    ratio = inertia_ratio(scn, run.active)
    modes = modes_of(scn)
    forcing = _beam_forcing(scn, run)
    scaled = forcing.a / np.repeat(1.0 + ratio, 2)[:, None]
    total = 2 * n + sum(m.size for _, m in mounts)
    pq, pv = _q_rows(n, total), _q_rows(n, total, 1)
    P = 0 if res is None else len(res.points)
    g = ExpSum.zero(2 * P) if res is None else res.loads(scn, run)
    if res is not None:
        g = concat(g, g.derivative())  # g, then g' at every point
    # the mount forces as weights of [z, g, g']
    m = len(mounts)
    H = np.zeros((m, total + 2 * P))
    phis = np.zeros((n, m))
    offsets = []
    off = 2 * n
    for k, (position, mt) in enumerate(mounts):
        phis[:, k] = mode_shapes(scn, position)
        H[k, :total] = -mt.stiffness * (phis[:, k] @ pq) - mt.damping * (phis[:, k] @ pv)
        H[k, off : off + mt.size] += mt.force_x
        if res is not None:
            p = res.index(position)
            H[k, total + p] -= mt.stiffness
            H[k, total + P + p] -= mt.damping
        offsets.append(off)
        off += mt.size
    flex = np.zeros((P, m))
    if res is not None and m:
        idx = [res.index(x) for x, _ in mounts]
        flex = res.flex[:, idx]  # (P, m)
        stiff = np.array([mt.stiffness for _, mt in mounts])
        H = np.linalg.solve(np.eye(m) + stiff[:, None] * flex[idx], H)

    def weights(x: float) -> Real:
        w = np.zeros(total + 2 * P)
        w[:total] = mode_shapes(scn, x) @ pq
        if res is not None:
            p = res.index(x)
            w[total + p] = 1.0
            if m:
                w += flex[p] @ H
        return w

    rest = np.zeros((*scaled.shape[:-2], total - 2 * n, forcing.s.size))
    u = ExpSum(forcing.s, forcing.q, np.concatenate([scaled, rest], axis=-2))
    if not mounts:
        eig = _beam_eigen(modes.omega, modes.zeta, ratio)
        state, ends = respond_run(eig, u, z0, run.lengths)
        return Core(state, concat(state, g) if P else state, pq, pv, [], weights, ends)
    F = np.zeros((total, total))
    i = np.arange(n)
    F[2 * i, 2 * i + 1] = 1.0
    F[2 * i + 1, 2 * i] = -(modes.omega**2) / (1.0 + ratio)
    F[2 * i + 1, 2 * i + 1] = -2.0 * modes.zeta * modes.omega / (1.0 + ratio)
    gain = 1.0 / (modes.mass * (1.0 + ratio))
    into = np.zeros((total, total + 2 * P))  # the forcing of z by [z, g, g']
    into[2 * i + 1] = (gain[:, None] * phis) @ H
    for (position, mt), o in zip(mounts, offsets, strict=True):
        rows = slice(o, o + mt.size)
        F[rows, rows] += mt.A
        velocity = np.zeros(total + 2 * P)
        velocity[:total] = mode_shapes(scn, position) @ pv
        if res is not None:
            velocity[total + P + res.index(position)] = 1.0
        into[rows] += np.outer(mt.b_y, weights(position)) + np.outer(mt.b_v, velocity)
    F += into[:, :total]
    if P:
        u = _plus(u, g.project(into[:, total:]))
    state, ends = respond_run(Eigen.of(F), u, z0, run.lengths)
    return Core(state, concat(state, g) if P else state, pq, pv, offsets, weights, ends)


def _strokes(scn: Scenario, core: Core, offsets: Sequence[int]) -> list[ExpSum]:
    """Each beam absorber's stroke ``Z - Y`` (m) from a segment's `core` holding its
    ``[Z, Z']`` at `offsets`."""
    if not scn.beam_absorbers:
        return []
    w = np.zeros((len(offsets), core.ext.channels))
    for k, (ab, o) in enumerate(zip(scn.beam_absorbers, offsets, strict=True)):
        w[k, o] = 1.0
        w[k] -= core.weights(ab.position)
    return [core.ext.project(w)]


def _base(scn: Scenario, j: int, core: Core, run: Run) -> ExpSum:
    """Base motion Y (m) of subsystem j from the `core` of `run`."""
    sub = scn.subsystems[j]
    if sub.mount is not None:
        return core.deflections([sub.mount])
    axle = scn.riding_axle(sub)
    if axle in run.active:
        q = core.state.project(core.pq)
        return _riding_base(q, *modes_of(scn).along(*_travel(scn, axle, run)))
    return ExpSum.zero(1)


def _more_strokes(states: Sequence[ExpSum], mats: Sequence[SubsystemMatrices]) -> list[ExpSum]:
    """The strokes of every absorber beyond each subsystem's first (`solver.channels`), from
    the subsystems' `states`."""
    return [
        x.project(mt.outputs[3:]) for x, mt in zip(states, mats, strict=True) if mt.absorbers > 1
    ]


def _core_state(scn: Scenario, tmds: Sequence[SubsystemMatrices]) -> Real:
    """The initial state of the beam modes and beam absorbers: at rest."""
    return np.zeros(2 * scn.mode_count + sum(m.size for m in tmds))


def base_motions(scn: Scenario, j: int) -> list[tuple[float, float, ExpSum]]:
    """``(start, length, Y)`` per segment for subsystem j under one-way coupling."""
    if not applies(scn) or scn.coupling == Coupling.two_way:
        raise SolverError("`scn`: base motions exist apart from the absorber only one-way")
    tmds = [beam_absorber_matrices(a) for a in scn.beam_absorbers]
    z_core = _core_state(scn, tmds)
    res = residual(scn)

    def solve(run: Run, z: Real) -> tuple[Core, Real]:
        core = _beam(scn, tmds, run, z, res)
        return core, core.ends[-1]

    out = []
    for part, core in solved(scn, res, solve, z_core):
        y = _base(scn, j, core, part)
        out += [(t0, h, y.take(i)) for i, t0, h in part.intervals()]
    return out


def cascade(
    scn: Scenario,
    mats: Sequence[SubsystemMatrices],
    tmds: Sequence[SubsystemMatrices],
    run: Run,
    z_core: Real,
    z_subs: list[Real],
    res: Residual | None = None,
) -> tuple[ExpSum, Real, list[Real]]:
    """One-way `run` from the state `z_core` of the beam modes and beam absorbers (matrices
    `tmds`) and the subsystem states `z_subs` at its start: the output channels over its
    intervals (stacked), and the core's and subsystems' states at its end (`res`: the static
    correction). Raises `solver.expsum.ResonanceError` as `solver.expsum.respond_run`."""
    core = _beam(scn, tmds, run, z_core, res)
    parts = [core.deflections([scn.beam.midspan])]
    new_subs, states = [], []
    for j, (mt, x0) in enumerate(zip(mats, z_subs, strict=True)):
        y = _base(scn, j, core, run)
        x, ends = respond_run(mt.eigen, _base_input(y, mt), x0, run.lengths)
        parts.append(_subsystem_outputs(x, y, mt))
        new_subs.append(ends[-1])
        states.append(x)
    parts += _stations(scn, core)
    parts += _strokes(scn, core, core.offsets)
    parts += _more_strokes(states, mats)
    return concat(*parts), core.ends[-1], new_subs


def coupled(
    scn: Scenario,
    mats: Sequence[SubsystemMatrices],
    tmds: Sequence[SubsystemMatrices],
    run: Run,
    z_core: Real,
    z_subs: list[Real],
    res: Residual | None = None,
) -> tuple[ExpSum, Real, list[Real]]:
    """Two-way `run` with fixed subsystems, as `cascade`: beam, beam absorbers and
    subsystems as one system."""
    mounts = [(a.position, m) for a, m in zip(scn.beam_absorbers, tmds, strict=True)]
    for sub, mt in zip(scn.subsystems, mats, strict=True):
        assert sub.mount is not None
        mounts.append((sub.mount, mt))
    core = _system(scn, mounts, run, np.concatenate([z_core, *z_subs]), res)
    parts = [core.deflections([scn.beam.midspan])]
    B = len(tmds)
    total = core.state.channels
    states = []
    for sub, mt, o in zip(scn.subsystems, mats, core.offsets[B:], strict=True):
        assert sub.mount is not None
        x = core.state.project(np.eye(total)[o : o + mt.size])
        parts.append(_subsystem_outputs(x, core.deflections([sub.mount]), mt))
        states.append(x)
    parts += _stations(scn, core)
    parts += _strokes(scn, core, core.offsets[:B])
    parts += _more_strokes(states, mats)
    end = core.ends[-1]
    subs = [end[o : o + mt.size] for o, mt in zip(core.offsets[B:], mats, strict=True)]
    return concat(*parts), end[: z_core.size], subs
