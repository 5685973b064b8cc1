"""The moving-mass path: Gauss collocation of the modal equations, compiled.

Under ``moving_mass`` each load adds its full inertia at its contact point: a mass, damping and
stiffness of rank one per load, moving with it, on top of the modal oscillators. The system
``y' = F(t) y + b(t)`` (beam modes ``[q_m, q_m']`` then each subsystem's state) has no closed
form, and its highest modes are stiff. It is integrated by Gauss-Legendre collocation with
`STAGES` stages (order ``2 STAGES``, A-stable, so the step follows accuracy, not the highest
mode): ``F(t) = F0 + U(t) W(t)`` with ``F0`` block-diagonal (one 2 x 2 block per mode, one
block per subsystem) and ``U W`` of rank ``loads + subsystems`` (``+ subsystems`` again under
two-way coupling), so each step solves its stage equations by the Woodbury identity: block
inverses fixed per step length, and one small dense system. The step is halved until a
Richardson estimate of the peaks' error meets `COLLOCATION_RTOL` and a bound on what the
unresolved modes can do to a peak meets `UNRESOLVED_RTOL`; segments without a load on the
beam take the closed form. Peaks come from the accepted pass's step ends, refined by Brent's
search in which every value is one collocation step from the step end before it. Every load
model, coupling and mount is covered; the time-integration path (`solver.integrate`) is its
independent check.

Under one-way coupling no subsystem moves the beam, so a beam's passes are kept (`_Beam`):
another absorber on it solves only its subsystem, exactly, on the kept base motion
(`_on_traces`), which also serves many designs at once (`base_trace`, for `solver.batch`) and,
fitted as exponential sums, the casadi twin (`base_motions`, for `optim.twin`).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import itertools
import math
import threading
import time
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
import scipy.ndimage
from numpy.typing import NDArray

from solver import channels, closed_form
from solver._batch_poles import matrices, modes
from solver._batch_stepped import CHANNELS as STEPPED
from solver._batch_stepped import DEGREE, Trace, hermite, stepped_peaks
from solver.channels import PER_SUBSYSTEM
from solver.errors import SolverError
from solver.expsum import MAX_CONDITION, DefectiveError, ExpSum
from solver.integrate import TimeLimitError, check_stop, end_time, fold_samples
from solver.models import QUANTITIES, Coupling, LoadModel, Scenario
from solver.peaks import segment_peaks
from solver.system import (
    SubsystemMatrices,
    beam_omegas,
    events,
    inertia_ratio,
    on_beam,
    subsystem_matrices,
    wavenumbers,
)
from solver.tolerances import COLLOCATION_RTOL, COLLOCATION_STEP

Real = NDArray[np.float64]
Int = NDArray[np.int64]
Cplx = NDArray[np.complex128]

#: Stages of the Gauss-Legendre collocation (order ``2 * STAGES``).
STAGES = 3
#: Largest ``steps * state size`` one simulation may take: its time and memory bound (the
#: step-end states are kept, 8 bytes each).
MAX_WORK = 10_000_000
#: Steps integrated between two looks at the clock.
CHUNK = 512
#: One-way beams whose passes (and base-motion traces) are kept at most (`KEPT_BYTES` too).
TRACES = 8
#: Halvings of the step at most (each doubles the work).
MAX_HALVINGS = 8
#: A pass is accepted when its change from the last has fallen by this factor at least since
#: the halving before (order 3 or more seen: the asymptotic range, where the estimate holds)...
CONVERGING = 8.0
#: ... or when the change is this small (relative): at rounding level, where it no longer
#: falls, or so far below the tolerance that no plausible order hides a larger error.
ROUNDING = 1e-9
#: Samples of each closed-form segment compared between passes.
PROBES = 64
#: Iterations at most of the search refining a peak's time.
REFINE_STEPS = 60
#: The search stops when the peak's time is known to this fraction of its bracket.
REFINE_XTOL = 1e-7
#: State slots per subsystem at least (two-state subsystems leave the absorber's pair at
#: zero; a subsystem with several absorbers widens every slot to its state).
SUB = 4
#: Bound (relative) on what the modes a step leaves unresolved may do to a peak
#: (`_unresolved`, a pessimistic bound: it takes every such mode's phase as lost).
UNRESOLVED_RTOL = 1e-6
#: A collocated peak below this fraction of its channel's largest value is not the peak.
CONTENDER = 0.99
#: A halving is skipped when the trends of the estimates say it would miss the tolerance by
#: this factor at least.
SKIP = 4.0
#: Step ends either side of a channel's contenders compared between passes (`_change`).
NEAR = 2
#: Numerator of the collocation's stability function ``R(z) = P(z) / P(-z)`` (the diagonal
#: Pade approximant of ``exp(z)``), by power: ``s! (2s - j)! / ((2s)! j! (s - j)!)``.
PADE = np.array(
    [
        math.factorial(STAGES)
        * math.factorial(2 * STAGES - j)
        / (math.factorial(2 * STAGES) * math.factorial(j) * math.factorial(STAGES - j))
        for j in range(STAGES + 1)
    ]
)


def _phase_range() -> float:
    """The first positive root of ``Im P(i theta)``: below it the phase of ``P(i theta)`` is
    continuous under ``arctan2`` (``P(i theta)`` has not yet crossed the negative real axis)."""
    odd = np.zeros(STAGES + 1)
    odd[1::2] = PADE[1::2] * (-1.0) ** np.arange(odd[1::2].size)  # Im P(i theta), by power
    roots = np.roots(odd[::-1])
    positive = [r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 1e-9]
    return min(positive, default=math.inf)


#: Below this ``h omega`` `phase_error` is exact; above it a step's phase is taken as lost.
PHASE_RANGE = _phase_range()


def phase_error(theta: Real) -> Real:
    """Phase error (rad) of one collocation step on an undamped oscillation, ``theta = h
    omega``: ``|arg R(i theta) - theta|``, with ``arg R(i theta) = 2 arg P(i theta)``; pi
    beyond `PHASE_RANGE`."""
    z = 1j * theta
    p = np.polynomial.polynomial.polyval(z, PADE)
    return np.where(theta < PHASE_RANGE, np.abs(2.0 * np.angle(p) - theta), np.pi)


def _butcher(s: int) -> tuple[Real, Real, Real]:
    """Nodes c, matrix A and end weights d of s-stage Gauss collocation.

    ``d = b A^-1`` gives the step's end from its stages, ``y1 = y0 + sum_l d_l (Y_l - y0)``.
    """
    x, w = np.polynomial.legendre.leggauss(s)
    c = (x + 1.0) / 2.0
    V = np.vander(c, s, increasing=True)  # V[l, p] = c_l**p
    coef = np.linalg.inv(V)  # column m: the Lagrange polynomial of node m, by power
    powers = np.arange(1, s + 1)
    A = (np.power.outer(c, powers) / powers) @ coef
    b = w / 2.0
    return c, A, b @ np.linalg.inv(A)


NODES, BUTCHER, END = _butcher(STAGES)


@dataclass(frozen=True)
class Layout:
    """Arrays the compiled kernels read: beam, loads and subsystems of one scenario."""

    omega: Real
    kappa: Real
    zeta: float
    gain: float
    gravity: float
    load_mass: Real
    load_speed: Real
    load_entry: Real
    sub_matrix: Real  # (J, P, P), P = `slot`
    sub_absorbers: Int  # (J,): absorbers per subsystem
    sub_in: Real  # (J, 2): weights of Y and Y' in the velocity row
    sub_force: Real  # (J, 2): K1, C1
    sub_pos: Real  # (J,): fixed position, or NaN when riding
    sub_load: Int  # (J,): the load it rides, or -1
    two_way: bool
    full_mass: bool  # moving_mass: inertia, Coriolis and centripetal terms of each load
    stations: Real  # (S,): where the beam's deflection and acceleration are reported, m

    @property
    def size(self) -> int:
        """State dimension."""
        return 2 * self.omega.size + self.sub_matrix.shape[1] * self.sub_pos.size


def slot(mats: list[SubsystemMatrices]) -> int:
    """State slots per subsystem: `SUB`, or the largest subsystem's state."""
    return max([SUB, *(m.size for m in mats)])


def covers(scn: Scenario) -> bool:
    """Whether the collocation covers `scn` (`Scenario.collocated`): modes ``sin(m pi x /
    l)`` (one pinned-pinned span), whose harmonic recurrence its kernels evaluate, and no
    beam absorbers."""
    return scn.collocated


def layout(scn: Scenario, mats: list[SubsystemMatrices]) -> Layout:
    """The kernels' view of `scn` with subsystem state matrices `mats`."""
    J = len(mats)
    P = slot(mats)
    A = np.zeros((J, P, P))
    inputs, forces = np.zeros((J, 2)), np.zeros((J, 2))
    pos, ride = np.full(J, np.nan), np.full(J, -1, np.int64)
    for j, (sub, mt) in enumerate(zip(scn.subsystems, mats, strict=True)):
        A[j, : mt.size, : mt.size] = mt.A
        inputs[j] = mt.b_y[1], mt.b_v[1]
        forces[j] = mt.stiffness, mt.damping
        axle = scn.riding_axle(sub)
        if axle is None:
            assert sub.mount is not None
            pos[j] = sub.mount
        else:
            ride[j] = axle
    if not covers(scn):
        raise SolverError(
            "`beam`: the collocation covers one pinned-pinned span; other supports and "
            "spans take the closed form or the time integration"
        )
    kappa = wavenumbers(scn)  # harmonic: the kernels' mode shapes are `_harmonics`
    return Layout(
        omega=beam_omegas(scn),
        kappa=kappa,
        zeta=scn.beam.damping_ratio,
        gain=2.0 / scn.beam.total_mass,
        gravity=scn.gravity,
        load_mass=np.array([ld.mass for ld in scn.axles], float),
        load_speed=np.array([ld.speed for ld in scn.axles], float),
        load_entry=np.array([ld.entry_time for ld in scn.axles], float),
        sub_matrix=A,
        sub_absorbers=np.array([m.absorbers for m in mats], np.int64),
        sub_in=inputs,
        sub_force=forces,
        sub_pos=pos,
        sub_load=ride,
        two_way=scn.coupling == Coupling.two_way,
        full_mass=scn.load_model == LoadModel.moving_mass,
        stations=np.array(scn.stations, float),
    )


def step_length(scn: Scenario, mats: list[SubsystemMatrices]) -> float:
    """First collocation step tried, s: `COLLOCATION_STEP` over the fastest of the first beam
    mode, the subsystems' own frequencies and the loads' passage frequencies ``m pi v / l`` of
    the modes kept. `collocate` halves it until its error estimate meets `COLLOCATION_RTOL`;
    the higher beam modes are integrated stably (A-stability) at a step they need not set."""
    omega = beam_omegas(scn)
    rates = [float(omega[0])]
    rates += [float(np.abs(np.linalg.eigvals(m.A)).max()) for m in mats]
    rates += [ld.speed * scn.mode_count * np.pi / scn.beam.length for ld in scn.axles]
    return COLLOCATION_STEP / max(rates)


@dataclass(frozen=True)
class Collocated:
    """Peaks (value, time) per output channel and optional series of one simulation.

    `steps` counts the collocation steps of the accepted run, `error` is its estimated
    largest relative error of a peak (Richardson: the change from the run at twice the step
    over ``2**(2 STAGES) - 1``).
    """

    values: Real
    times: Real
    series: Real | None
    steps: int
    error: float


@dataclass
class _Run:
    """One pass over the window at one step: what the next pass is compared with."""

    values: Real  # peaks over the collocated segments (at the step ends until `_refined`)
    times: Real
    pieces: list[tuple[float, float, ExpSum | tuple[Real, System]]]  # (t0, h or length, ...)
    probes: list[Real]  # outputs of each closed-form segment at a few times
    grids: list[Real]  # outputs of each collocated segment at its step ends
    steps: int
    coarser: _Run | None = None  # accepted: the pass it was compared with, `factor` x the step
    factor: int = 1
    level: int = 0  # halvings of `step_length`


@dataclass(frozen=True)
class _Plan:
    """What every pass of a scenario shares: the kernels' layout, the segments between events
    with the loads on the beam, and each segment's steps at `step_length` (doubled per level:
    every pass's step ends are the next one's)."""

    scn: Scenario
    lay: Layout
    spans: list[tuple[float, float, Int]]
    first: list[int]

    @classmethod
    def of(cls, scn: Scenario, mats: list[SubsystemMatrices]) -> _Plan:
        t_ev = events(scn)
        spans = [(float(a), float(b)) for a, b in itertools.pairwise(t_ev) if b > a]
        plans = [(a, b, np.array(on_beam(scn, 0.5 * (a + b)), np.int64)) for a, b in spans]
        h = step_length(scn, mats)
        first = [math.ceil((b - a) / h) for a, b, _ in plans]
        return cls(scn, layout(scn, mats), plans, first)

    def work(self, level: int) -> int:
        """Collocation steps of a pass at `level`."""
        return sum(
            n << level
            for n, (_, _, act) in zip(self.first, self.spans, strict=True)
            if _stepped(self.scn, act)
        )

    def allows(self, level: int) -> bool:
        """Whether a pass at `level` is within `MAX_HALVINGS` and `MAX_WORK`."""
        return level <= MAX_HALVINGS and self.work(level) * self.lay.size <= MAX_WORK


def collocate(
    scn: Scenario,
    mats: list[SubsystemMatrices],
    samples: int = 0,
    *,
    time_limit: float | None = None,
    traces: bool = True,
) -> Collocated:
    """Simulate `scn`: peaks per channel (`solver.channels`) and optional series.

    Segments (between events) with a load on the beam, or a riding subsystem coupled both
    ways, are integrated by Gauss collocation; the others are linear time-invariant and take
    the closed form from the state the collocation reached. The step starts at
    `step_length` and is halved until two passes agree: the peaks' estimated error is at most
    `COLLOCATION_RTOL` (relative, with a floor of 1e-9 of the largest peak of the same unit).

    Parameters
    ----------
    scn : Scenario
        Any scenario; the moving-mass terms apply when its load model is ``moving_mass``.
    mats : list of SubsystemMatrices
        Per subsystem, its state matrices.
    samples : int
        Evenly spaced series samples over the window (0: none).
    time_limit : float or None
        Wall-time bound, s; beyond it, or beyond the enclosing `solver.integrate.deadline`,
        `TimeLimitError` is raised.
    traces : bool
        Peaks of one-way subsystems with an absorber from `_on_traces` (a kept pass of the same
        beam, each absorber's subsystem exact on its base motion) where it meets the same
        tolerances; False: every subsystem collocated with the beam.
    """
    if traces and not samples:
        out = _on_traces(scn)
        if out is not None:
            return out
    run, error = _accepted(scn, mats, time_limit)
    col = _assemble(run, scn, samples, _unused(scn), error)
    if scn.coupling == Coupling.one_way:
        beam = _Beam.of(scn, mats, run, error)
        beam.peaks = None if samples else col
        _keep(beam)
    return col


def _on_traces(scn: Scenario) -> Collocated | None:
    """Peaks of a one-way scenario with absorbers from its beam's kept pass (`_Beam`): each
    absorber's subsystem exact on its base motion (`solver._batch_stepped`), on the accepted
    pass's trace and, for the Richardson estimate, on the coarser one's.

    None (the caller collocates the whole scenario) when it is coupled both ways, has no
    absorber or several on a subsystem; when no pass of its beam is kept, or the kept one has
    an absorber on a subsystem this one has without, or several on one; when a subsystem is
    (nearly) defective; or when the design misses `COLLOCATION_RTOL` or `UNRESOLVED_RTOL`
    even after `REFINE_BEAM` halvings of the kept beam's step.
    """
    fitted = [j for j, sub in enumerate(scn.subsystems) if sub.absorber is not None]
    several = any(sub.absorbers is not None for sub in scn.subsystems)
    if scn.coupling == Coupling.two_way or not fitted or several:
        return None  # (the designs below are one absorber each)
    beam = _kept(scn)
    if beam is None or any(
        (not sub.fitted and kept.fitted) or kept.absorbers is not None
        for sub, kept in zip(scn.subsystems, beam.scn.subsystems, strict=True)
    ):
        return None  # its channels are the kept pass's own: without absorber there too
    designs = []
    rate = 0.0
    for j in fitted:
        sub, absorber = scn.subsystems[j], scn.subsystems[j].absorber
        assert absorber is not None
        d = np.array([[absorber.mass, absorber.stiffness, absorber.damping]])
        lam, V, Vinv, cond = modes(sub.mass, sub.stiffness, sub.damping, d)
        if not cond[0] <= MAX_CONDITION:
            return None
        designs.append((j, (matrices(sub.mass, sub.stiffness, sub.damping, d), lam, V, Vinv)))
        rate = max(rate, float(np.abs(lam.imag).max()))  # its fastest oscillation, rad/s
    first = beam.level_for(rate)  # a fast absorber needs its base motion finer
    for level in range(first, first + REFINE_BEAM + 1):
        run = beam.at(level)
        if run is None or run.coarser is None:
            return None
        out = _designed(scn, designs, beam, level)
        if out is not None:
            return out
    return None


def _designed(
    scn: Scenario,
    designs: list[tuple[int, tuple[Real, Cplx, Cplx, Cplx]]],
    beam: _Beam,
    level: int,
) -> Collocated | None:
    """`_on_traces` on the kept beam's pass at `level`, `designs` the absorbers' subsystems
    (index, and state matrix, poles, eigenvectors and their inverses): None when a peak
    misses a tolerance."""
    run = beam.at(level)
    assert run is not None and run.coarser is not None
    values, times = beam.assembled().values.copy(), beam.assembled().times.copy()
    rows, coarse = [], []
    for j, eig in designs:
        fine, when = stepped_peaks(*eig, beam.trace(j, level)[0])
        rough, _ = stepped_peaks(*eig, beam.trace(j, level, coarser=True)[0])
        at = [channels.channel(j, q) for q in STEPPED]
        values[at], times[at] = fine[0], when[0]
        rows += at
        coarse.append(rough[0])
    scale = _floored(values, _units(scn))
    change = float((np.abs(values[rows] - np.concatenate(coarse)) / scale[rows]).max())
    richardson = _richardson(change, run.factor)
    unresolved = _bound(run, values, times, scale, np.array(rows))
    if richardson > COLLOCATION_RTOL or unresolved > UNRESOLVED_RTOL:
        return None
    error = max(beam.errors[level], richardson, unresolved)
    return Collocated(values, times, None, run.steps, error)


#: Halvings of a kept beam's step at most that a design may ask for beyond the level its
#: fastest pole needs (each pass kept for the next design).
REFINE_BEAM = 2


@dataclass
class _Beam:
    """The accepted pass of a one-way scenario `scn` (its matrices `mats`) and the finer
    passes designs asked for, kept for the base motions they hold: under one-way coupling no
    subsystem moves the beam, so every absorber design on the same beam shares them.

    `runs` and `errors` hold each pass and its estimated error by level (halvings of
    `step_length`); the accepted pass is the coarsest.
    """

    scn: Scenario
    mats: list[SubsystemMatrices]
    runs: dict[int, _Run]
    errors: dict[int, float]
    traces: dict[tuple[int, int, bool], tuple[Trace, float]]
    peaks: Collocated | None = None

    @classmethod
    def of(cls, scn: Scenario, mats: list[SubsystemMatrices], run: _Run, error: float) -> _Beam:
        return cls(scn, mats, {run.level: run}, {run.level: error}, {})

    @property
    def run(self) -> _Run:
        """The accepted pass."""
        return self.runs[min(self.runs)]

    @property
    def error(self) -> float:
        """The accepted pass's estimated error."""
        return self.errors[min(self.runs)]

    def trace(self, j: int, level: int, coarser: bool = False) -> tuple[Trace, float]:
        """Subsystem j's base-motion trace and peak of |Y| (m) on the pass at `level` (or on
        the coarser one it was compared with)."""
        run = self.at(level)
        assert run is not None
        if coarser:
            assert run.coarser is not None
            if self.runs.get(run.coarser.level) is run.coarser:
                return self.trace(j, run.coarser.level)  # a kept level: its trace is there
            run = run.coarser
        key = (j, level, coarser)
        if key not in self.traces:
            self.traces[key] = _trace(self.scn, j, self.mats, run)
        return self.traces[key]

    @functools.cached_property
    def plan(self) -> _Plan:
        """The passes' shared plan."""
        return _Plan.of(self.scn, self.mats)

    def level_for(self, rate: float) -> int:
        """The coarsest level whose step resolves `rate` (rad/s, a design's fastest
        oscillation) as the accepted pass's does the scenario's fastest significant frequency,
        and no coarser than that pass: a fast absorber resonates with base motion the beam's
        own step interpolates too coarsely."""
        level = self.run.level
        h = step_length(self.scn, self.mats) / 2**level
        return level + max(0, math.ceil(math.log2(max(h * rate / COLLOCATION_STEP, 1.0))))

    def at(self, level: int) -> _Run | None:
        """The pass at `level`, collocated (and kept) if it is not yet, each compared with
        the one before; None when `MAX_HALVINGS` or `MAX_WORK` forbid it."""
        while max(self.runs) < level:
            top = max(self.runs)
            if not self.plan.allows(top + 1):
                return None
            self._halve(top)
        return self.runs.get(level)

    def _halve(self, top: int) -> None:
        plan, prev = self.plan, self.runs[top]
        run = _pass(
            self.scn,
            self.mats,
            plan.lay,
            plan.spans,
            [n << (top + 1) for n in plan.first],
            _unused(self.scn),
            _Clock(end_time(None), time.perf_counter()),
        )
        change = _change(prev, run, self.scn, 2)
        self.errors[top + 1] = max(_richardson(change, 2), _unresolved(run))
        self.runs[top + 1] = _refined(run, prev, 2, top + 1)
        _keep(self)  # its size grew: the others may have to make room

    def assembled(self) -> Collocated:
        """The accepted pass's peaks, its closed-form segments' included."""
        if self.peaks is None:
            self.peaks = _assemble(self.run, self.scn, 0, _unused(self.scn), self.error)
        return self.peaks

    @property
    def bytes(self) -> int:
        """Memory its passes' states take."""
        runs = [*self.runs.values()]
        if self.run.coarser is not None:
            runs.append(self.run.coarser)
        return sum(
            piece[0].nbytes for r in runs for _, _, piece in r.pieces if isinstance(piece, tuple)
        )


#: Memory (bytes) the kept beams' passes may take; the least recently used go first.
KEPT_BYTES = 256 * 2**20
_BEAMS: collections.OrderedDict[str, _Beam] = collections.OrderedDict()
_BEAMS_LOCK = threading.Lock()


def _key(scn: Scenario) -> str:
    """What a one-way scenario's base motions depend on: all of it but the absorbers."""
    return scn.without_absorbers().model_dump_json(warnings=False)


def _kept(scn: Scenario) -> _Beam | None:
    with _BEAMS_LOCK:
        hit = _BEAMS.get(_key(scn))
        if hit is not None:
            _BEAMS.move_to_end(_key(scn))
        return hit


def _keep(beam: _Beam) -> None:
    with _BEAMS_LOCK:
        _BEAMS.setdefault(_key(beam.scn), beam)
        while len(_BEAMS) > TRACES or (
            len(_BEAMS) > 1 and sum(b.bytes for b in _BEAMS.values()) > KEPT_BYTES
        ):
            _BEAMS.popitem(last=False)


def forget_beams() -> None:
    """Drop the kept passes (for benchmarks that time a first simulation)."""
    with _BEAMS_LOCK:
        _BEAMS.clear()


def _beam(scn: Scenario) -> _Beam:
    """The kept `_Beam` of a one-way scenario, collocated (and kept) if none is."""
    if scn.coupling == Coupling.two_way:
        raise SolverError("`scn`: a base motion apart from the absorber exists only one-way")
    beam = _kept(scn)
    if beam is None:
        mats = [subsystem_matrices(s) for s in scn.subsystems]
        run, error = _accepted(scn, mats, None)
        beam = _Beam.of(scn, mats, run, error)
        _keep(beam)
    return beam


def _accepted(
    scn: Scenario, mats: list[SubsystemMatrices], time_limit: float | None
) -> tuple[_Run, float]:
    """The pass whose step meets `COLLOCATION_RTOL` and `UNRESOLVED_RTOL` (or the finest that
    `MAX_HALVINGS` and `MAX_WORK` allow), and its estimated error."""
    deadline = _Clock(end_time(time_limit), time.perf_counter())
    plan = _Plan.of(scn, mats)
    lay, plans, first, work = plan.lay, plan.spans, plan.first, plan.work
    skip = _unused(scn)
    if work(0) * lay.size > MAX_WORK:
        raise SolverError(
            f"`duration`: the collocation would take {work(0)} steps of a {lay.size}-state "
            f"system, more than {MAX_WORK:.0e} state-steps; use fewer modes or a shorter "
            "duration"
        )
    prev: _Run | None = None
    error = math.inf
    last: float | None = None  # the change at the comparison before
    bound: float | None = None  # `_unresolved` of the pass before
    level, level_prev = 0, 0
    while True:
        run = _pass(scn, mats, lay, plans, [n << level for n in first], skip, deadline)
        unresolved = _unresolved(run)
        richardson = math.inf
        if prev is not None:
            factor = 2 ** (level - level_prev)
            change = _change(prev, run, scn, factor)
            richardson = _richardson(change, factor)
            # the estimate holds in the asymptotic range only: the change must also have
            # fallen by `CONVERGING` since the comparison before (or be at rounding level)
            settled = last is not None and change <= last / CONVERGING
            error = max(richardson, unresolved)
            if (
                richardson <= COLLOCATION_RTOL
                and unresolved <= UNRESOLVED_RTOL
                and (settled or change <= ROUNDING)
            ):
                return _refined(run, prev, factor, level), error
            last = change
        # skip a halving that an estimate's trend (two passes at least) says cannot be enough
        hopeless = bound is not None and (
            unresolved * min(1.0, unresolved / bound) > SKIP * UNRESOLVED_RTOL
            or richardson / 2.0 ** (2 * STAGES) > SKIP * COLLOCATION_RTOL
        )
        older, factor = prev, 2 ** (level - level_prev)
        bound, prev, level_prev = unresolved, run, level
        for step in (2, 1) if hopeless else (1,):
            if plan.allows(level + step):
                level += step
                break
        else:  # the finest pass the bounds allow, its error reported
            return _refined(prev, older, factor, level_prev), error


def base_trace(scn: Scenario, j: int, rate: float = 0.0) -> tuple[Trace, float]:
    """Subsystem j's base motion under one-way coupling, step by step (for `solver.batch`):
    a quintic per step of the accepted collocation of the beam (closed-form segments cut to
    the same step), finer where designs as fast as `rate` (rad/s) need it (`trace_levels`),
    and the peak of |Y| (m)."""
    beam = _beam(scn)
    level = beam.level_for(rate)
    if beam.at(level) is None:  # as fine as the bounds allow
        level = max(beam.runs)
    return beam.trace(j, level)


def trace_levels(scn: Scenario, rates: Real) -> Int:
    """Per design as fast as `rates` (rad/s), the level of its `base_trace` (designs of one
    level share a trace)."""
    beam = _beam(scn)
    return np.array([beam.level_for(float(r)) for r in rates], np.int64)


def _trace(scn: Scenario, j: int, mats: list[SubsystemMatrices], run: _Run) -> tuple[Trace, float]:
    """`base_trace` from an accepted pass."""
    row = channels.channel(j, "beam_deflection")
    h_last = step_length(scn, mats)
    t0s, hs, coefs = [], [], []
    for k, (t0, width, piece) in enumerate(run.pieces):
        if isinstance(piece, ExpSum):
            t1 = run.pieces[k + 1][0] if k + 1 < len(run.pieces) else scn.window
            n = max(1, math.ceil((t1 - t0) / h_last))
            h = (t1 - t0) / n
            y = piece.project(np.eye(piece.channels)[row : row + 1])
            local = h * np.arange(n + 1.0)
            rates = np.vstack([y(local), y.derivative()(local), y.derivative().derivative()(local)])
        else:
            states, sy = piece
            h, n = width, states.shape[0] - 1
            h_last = h
            local = h * np.arange(n + 1.0)
            rates = _base_rates(states, t0 + local, j, sy)
        step = np.full(n, h)
        t0s.append(t0 + local[:-1])
        hs.append(step)
        coefs.append(hermite(step, rates[:, :-1], rates[:, 1:]))
    ycoef = np.vstack(coefs)
    wy, wv = mats[j].b_y[1], mats[j].b_v[1]
    deriv = np.zeros_like(ycoef)
    deriv[:, :-1] = ycoef[:, 1:] * np.arange(1, DEGREE + 1)
    trace = Trace(np.concatenate(t0s), np.concatenate(hs), ycoef, wy * ycoef + wv * deriv)
    return trace, max(float(run.values[row]), _free_peak(run, row))


def _free_peak(run: _Run, row: int) -> float:
    """The peak of channel `row` over the closed-form segments of a pass (the collocated ones
    hold none)."""
    best = 0.0
    for _, width, piece in run.pieces:
        if isinstance(piece, ExpSum):
            best = max(best, float(segment_peaks(piece, width)[0][row]))
    return best


def _pass(
    scn: Scenario,
    mats: list[SubsystemMatrices],
    lay: Layout,
    plans: list[tuple[float, float, Int]],
    counts: list[int],
    skip: NDArray[np.bool_],
    deadline: _Clock,
) -> _Run:
    """Collocate every segment that needs it, `counts` steps each; its peaks at the step ends."""
    ch = channels.total(scn)
    values, times = np.zeros(ch), np.zeros(ch)
    pieces: list[tuple[float, float, ExpSum | tuple[Real, System]]] = []
    probes: list[Real] = []
    grids: list[Real] = []
    y = np.zeros(lay.size)
    steps = 0
    for (t0, t1, active), n in zip(plans, counts, strict=True):
        seg = None
        if not _stepped(scn, active):
            try:
                seg, y_free = _free(scn, mats, y, t0, t1 - t0)
            except DefectiveError:  # a (nearly) defective subsystem: no eigenbasis to use
                seg = None
        if seg is None:
            if n * lay.size > MAX_WORK:  # a free segment the closed form could not take
                raise SolverError(
                    f"`duration`: the collocation would take {n} steps of a {lay.size}-state "
                    f"system where the closed form found no eigenbasis, more than {MAX_WORK:.0e}"
                    " state-steps; shorten the window"
                )
            h = (t1 - t0) / n
            sy = system(lay, active, float(inertia_ratio(scn, list(active))[0]))  # (sines: one R)
            states = _chunks(y, t0, h, n, sy, deadline, scn)
            if not np.isfinite(states[-1]).all():
                raise SolverError(
                    "`loads`: the response is not finite (the loads' masses, speeds or the "
                    "beam's properties overflow floating point); check their magnitudes"
                )
            x = _outputs(states, t0 + h * np.arange(n + 1.0), sy)
            x[skip] = 0.0
            best = np.abs(x).argmax(axis=1)
            top = np.abs(x[np.arange(ch), best])
            better = top > values
            values[better], times[better] = top[better], t0 + h * best[better]
            grids.append(x)
            pieces.append((t0, h, (states, sy)))
            y = states[-1]
            steps += n
        else:
            pieces.append((t0, t1 - t0, seg))
            probes.append(seg(np.linspace(0.0, t1 - t0, PROBES)))
            y = y_free
    return _Run(values, times, pieces, probes, grids, steps)


def _refined(run: _Run, coarser: _Run | None, factor: int, level: int) -> _Run:
    """The accepted pass (at `level`, compared with `coarser` at `factor` times its step)
    with its peaks refined between the step ends (`_fold`)."""
    values, times = np.zeros_like(run.values), np.zeros_like(run.times)
    grids = iter(run.grids)
    for t0, h, piece in run.pieces:
        if isinstance(piece, ExpSum):
            continue
        states, sy = piece
        t: Real = t0 + h * np.arange(states.shape[0], dtype=float)
        _fold(values, times, np.abs(next(grids)), t, states, t0, h, sy)
    return dataclasses.replace(
        run, values=values, times=times, coarser=coarser, factor=factor, level=level
    )


def _richardson(change: float, factor: int) -> float:
    """The finer pass's error estimated from its `change` from a pass `factor` times its step
    (the collocation's order ``2 STAGES``)."""
    return change / (factor ** (2.0 * STAGES) - 1.0)


def _change(a: _Run, b: _Run, scn: Scenario, factor: int) -> float:
    """Largest relative change of a peak between passes, and of a closed-form segment's probes.

    A peak's change is that of its channel at the coarser pass's step ends (every `factor`-th
    step end of the finer) where the channel is within `CONTENDER` of its largest value, and
    `NEAR` step ends either side: the refined peak lies there, and its error is theirs. (Away
    from the peaks the modes the step cannot resolve leave larger changes that do not reach
    a peak: `_unresolved` bounds what they can do to one.) Each channel's change is relative
    to its peak, with a floor of 1e-9 of the largest peak among the channels of the same unit
    (a channel that is zero up to rounding has no digits to converge).
    """
    scale = _scale(b, _units(scn))
    worst = 0.0
    for ga, gb in zip(a.grids, b.grids, strict=True):
        fine = gb[:, ::factor]
        near = scipy.ndimage.binary_dilation(
            np.abs(fine) >= CONTENDER * scale[:, None], np.ones((1, 2 * NEAR + 1), bool)
        )
        if near.any():
            worst = max(worst, float((np.abs(ga - fine) / scale[:, None])[near].max()))
    for pa, pb in zip(a.probes, b.probes, strict=True):
        worst = max(worst, float((np.abs(pa - pb).max(axis=1) / scale).max()))
    return worst


def _scale(run: _Run, unit: Real | Int) -> Real:
    """Per channel its largest value over a pass (collocated peaks and closed-form probes),
    with a floor of 1e-9 of the largest of the same `unit` (inf: none)."""
    scale = run.values.copy()
    for p in run.probes:
        scale = np.maximum(scale, np.abs(p).max(axis=1))
    return _floored(scale, unit)


def _floored(scale: Real, unit: Real | Int) -> Real:
    """`scale` with a floor of 1e-9 of its largest of the same `unit` (inf: none)."""
    floor = np.array([1e-9 * scale[unit == u].max() if np.isfinite(u) else 0.0 for u in unit])
    return np.maximum(np.maximum(scale, floor), 1e-300)


def _units(scn: Scenario) -> Int:
    """Per output channel, its unit: 0 metre, 1 metre per second, 2 metre per second squared."""
    J, S = len(scn.subsystems), len(scn.stations)
    out = np.zeros(channels.total(scn), np.int64)
    for j in range(J):
        out[channels.channel(j, "velocity")] = 1
        out[channels.channel(j, "acceleration")] = 2
    for k in range(S):
        out[channels.station(J, k, "acceleration")] = 2
    return out


def _assemble(
    run: _Run, scn: Scenario, samples: int, skip: NDArray[np.bool_], error: float
) -> Collocated:
    """The accepted pass's peaks, with its closed-form segments' peaks, and series if asked."""
    values, times = run.values.copy(), run.times.copy()
    t_series = np.linspace(0.0, scn.window, samples) if samples else np.zeros(0)
    series = np.zeros((values.size, samples)) if samples else None
    for k, (t0, width, piece) in enumerate(run.pieces):
        last = k == len(run.pieces) - 1
        t1 = run.pieces[k + 1][0] if not last else scn.window
        m = (t_series >= t0) & ((t_series < t1) | last)
        if isinstance(piece, ExpSum):
            v, tv = segment_peaks(piece, width)
            better = v > values
            values[better], times[better] = v[better], t0 + tv[better]
            if series is not None and m.any():
                series[:, m] = piece(t_series[m] - t0)
        elif series is not None and m.any():
            states, sy = piece
            series[:, m] = _dense(states, t0, width, t_series[m], sy, GAUSS)
    if series is not None:
        series[skip] = 0.0
    values[skip] = times[skip] = 0.0
    return Collocated(values, times, series, run.steps, error)


@dataclass(frozen=True)
class _Clock:
    """When a simulation must end (``time.perf_counter()``) and when it started."""

    end: float
    start: float


def _chunks(y: Real, t0: float, h: float, n: int, sy: System, clock: _Clock, scn: Scenario) -> Real:
    """States at the n + 1 step ends from y at t0, by chunks, watching the clock."""
    states = np.empty((n + 1, y.size))
    states[0] = y
    for i in range(0, n, CHUNK):
        check_stop()
        if time.perf_counter() > clock.end:
            raise TimeLimitError(
                f"`modes`: the collocation of this scenario ({scn.load_model}, {scn.mode_count} "
                f"modes over {scn.window:.3g} s) takes longer than the "
                f"{clock.end - clock.start:.3g} s allowed; use fewer modes or a shorter duration"
            )
        m = min(CHUNK, n - i)
        states[i : i + m + 1] = _integrate(states[i], t0 + i * h, h, m, sy, GAUSS)
    return states


def _stepped(scn: Scenario, active: Int) -> bool:
    """Whether a segment with loads `active` on the beam needs the collocation."""
    if active.size:
        return True
    riding = any(s.on_load is not None for s in scn.subsystems)
    return scn.coupling == Coupling.two_way and riding


def _unused(scn: Scenario) -> NDArray[np.bool_]:
    """Channels that stay zero: the absorber stroke of a subsystem without absorber."""
    out = np.zeros(channels.total(scn), bool)
    for j, sub in enumerate(scn.subsystems):
        out[channels.channel(j, "absorber_stroke")] = not sub.fitted
    return out


def _free(
    scn: Scenario, mats: list[SubsystemMatrices], y: Real, t0: float, length: float
) -> tuple[ExpSum, Real]:
    """Closed-form outputs of a segment without loads on the beam from state y, and its end."""
    n, P = scn.mode_count, slot(mats)
    z_subs = [y[2 * n + P * j : 2 * n + P * j + mt.size] for j, mt in enumerate(mats)]
    step = closed_form.coupled if scn.coupling == Coupling.two_way else closed_form.cascade
    out, z_beam, z_end = step(
        scn, mats, [], closed_form.Run.one([], t0, length), y[: 2 * n], z_subs
    )  # (no beam absorbers)
    end = np.zeros_like(y)
    end[: 2 * n] = z_beam
    for j, (mt, z) in enumerate(zip(mats, z_end, strict=True)):
        end[2 * n + P * j : 2 * n + P * j + mt.size] = z
    return out.take(0), end


def _fold(
    values: Real,
    times: Real,
    x: Real,
    t: Real,
    states: Real,
    t0: float,
    h: float,
    sy: System,
) -> None:
    """Fold one segment's |outputs| at the step ends into the peaks, refining contenders.

    A local maximum can exceed its best step end by ``1 - cos(theta / 2)`` for content at the
    step's resolved frequency (theta = `COLLOCATION_STEP`): every local maximum within twice
    that of the best is refined, the `INTEGRATE_CANDIDATES` highest per channel. (Modes the
    step does not resolve are too small to move a peak: `_unresolved`.)
    """
    margin = 1.0 - 2.0 * (1.0 - np.cos(0.5 * COLLOCATION_STEP))

    def brent(c: int, lo: float, hi: float) -> tuple[float, float]:
        v, tv = _brent(states, t0, h, c, lo, hi, sy, GAUSS)
        return float(v), float(tv)

    fold_samples(values, times, x, t, margin, brent)


def _unresolved(run: _Run) -> float:
    """Largest relative error that the beam modes' phase errors may leave in a peak.

    Gauss collocation keeps every mode's amplitude and errs in its phase by `phase_error` a
    step. Near each collocated peak (one period of the first mode either side) a mode's free
    oscillation is bounded by ``max |q_m''| / omega_m^2`` (its slow, forced part hardly
    accelerates); it reaches the channel through `_weights`. The sum over the modes of
    oscillation times what the accumulated phase error d (since the segment began) can move
    it, ``min(d, 2)``, over the channel's largest value anywhere, is the bound.
    """
    scale = _scale(run, np.full(run.values.size, np.inf))
    # a collocated peak far below the channel's largest value cannot become the peak
    contenders = np.flatnonzero(run.values >= CONTENDER * scale)
    return _bound(run, run.values, run.times, scale, contenders)


def _bound(run: _Run, values: Real, times: Real, scale: Real, rows: Int) -> float:
    """`_unresolved` of the peaks (`values`, `times`) of channels `rows`, relative to
    `scale`, on the beam modes of `run`."""
    worst = 0.0
    for t0, h, piece in run.pieces:
        if isinstance(piece, ExpSum):
            continue
        states, sy = piece
        weights = _weights(sy)
        reach = max(1, math.ceil(2.0 * np.pi / (sy.omega[0] * h)))
        nears: dict[int, Real] = {}  # per step end k, the oscillations about it
        for c in rows:
            k = round((times[c] - t0) / h)
            if not 0 <= k < states.shape[0]:
                continue
            if k not in nears:
                lo, hi = max(0, k - reach), min(states.shape[0], k + reach + 1)
                t = t0 + h * np.arange(lo, hi, dtype=float)
                acc = _modal_accelerations(states[lo:hi], t, sy)
                nears[k] = np.abs(acc).max(axis=0) / sy.omega**2
            # a phase error d moves an oscillation of amplitude a by 2 a |sin(d / 2)| at most
            phase = np.minimum(2.0, max(k, 1) * phase_error(h * sy.omega))
            worst = max(worst, float(weights[c] @ (nears[k] * phase)) / scale[c])
    return worst


def _weights(sy: System) -> Real:
    """Per output channel and beam mode, how a unit modal oscillation reaches the channel:
    the mode shape at its point (1 for a riding mount); a subsystem's acceleration through its
    base input's weights, its displacement, velocity and stroke filtered by the subsystem."""
    n, J = sy.omega.size, sy.sub_pos.size
    S = sy.station_phi.shape[0]
    weights = np.zeros((_channels(sy), n))
    extra = channels.count(J, S)  # the strokes past each subsystem's first
    weights[channels.MIDSPAN] = np.abs(np.sin(sy.kappa * 0.5 * np.pi / sy.kappa[0]))
    for k in range(S):  # a unit modal oscillation: phi at the station, omega^2 phi accelerated
        weights[channels.station(J, k, "deflection")] = np.abs(sy.station_phi[k])
        weights[channels.station(J, k, "acceleration")] = np.abs(sy.station_phi[k]) * sy.omega**2
    for j in range(J):
        shape = np.ones(n) if sy.riding[j] else np.abs(np.sin(sy.kappa * sy.sub_pos[j]))
        shape = shape if sy.mounted[j] else np.zeros(n)
        # the base input ``wy Y + wv Y'`` drives the velocity row: at omega_m above the
        # subsystem X follows Y by about |wy + i omega_m wv| / omega_m^2
        drive = np.hypot(sy.sub_in[j, 0], sy.omega * sy.sub_in[j, 1])
        filtered = shape * np.minimum(1.0, drive / sy.omega**2)
        for q, w in zip(
            QUANTITIES,
            (filtered, filtered * sy.omega, shape * drive, shape, filtered, shape),
            strict=True,
        ):
            weights[channels.channel(j, q)] = w
        for _ in range(1, sy.sub_absorbers[j]):
            weights[extra] = filtered
            extra += 1
    return weights


# ---------------------------------------------------------------------------------------------
# compiled kernels: `System` is one segment's equations, `Gauss` the collocation's coefficients


class System(NamedTuple):
    """One segment's equations, as the kernels read them (J subsystems, k loads on the beam)."""

    omega: Real  # unloaded circular frequencies of the modes, rad/s
    kappa: Real  # wavenumbers m pi / st, 1/m
    zeta: float  # modal damping ratio
    gain: float  # 2 / (rho A st), 1/kg
    grav: float  # m/s^2
    inertia: float  # 1 + R of the linear-inertia model (else 1)
    inert_mass: Real  # (k,) the loads' masses where their inertia acts (moving_mass), else 0
    load_mass: Real  # (k,) kg
    load_v: Real  # (k,) m/s
    load_t: Real  # (k,) entry times, s
    sub_matrix: Real  # (J, P, P) state matrices (P: the slot)
    sub_absorbers: Int  # (J,) absorbers per subsystem
    sub_in: Real  # (J, 2) weights of Y and Y' in the velocity row
    sub_force: Real  # (J, 2) K1, C1
    sub_pos: Real  # (J,) fixed positions, m (riding: unused)
    sub_phi: Real  # (J, n) the mode shapes at the fixed positions (riding: unused)
    ride_v: Real  # (J,) speed of the load ridden, m/s
    ride_t: Real  # (J,) its entry time, s
    riding: NDArray[np.bool_]  # (J,)
    mounted: NDArray[np.bool_]  # (J,) on the beam (riding: its load is on the beam)
    two_way: bool
    station_phi: Real  # (S, n) the mode shapes at the stations


class Gauss(NamedTuple):
    """Gauss collocation coefficients: nodes c, matrix A, end weights d (see `_butcher`)."""

    c: Real
    A: Real
    d: Real


GAUSS = Gauss(NODES, BUTCHER, END)


def system(lay: Layout, active: Int, ratio: float) -> System:
    """The kernels' equations of a segment with loads `active` on the beam and inertia ratio
    `ratio` (linear inertia's R, else 0)."""
    riding = lay.sub_load >= 0
    ridden = np.where(riding, lay.sub_load, 0)
    on = np.isin(lay.sub_load, active) & riding
    return System(
        omega=lay.omega,
        kappa=lay.kappa,
        zeta=lay.zeta,
        gain=lay.gain,
        grav=lay.gravity,
        inertia=1.0 + ratio,
        inert_mass=lay.load_mass[active] if lay.full_mass else np.zeros(active.size),
        load_mass=lay.load_mass[active],
        load_v=lay.load_speed[active],
        load_t=lay.load_entry[active],
        sub_matrix=lay.sub_matrix,
        sub_absorbers=lay.sub_absorbers,
        sub_in=lay.sub_in,
        sub_force=lay.sub_force,
        sub_pos=np.nan_to_num(lay.sub_pos),
        sub_phi=np.sin(np.outer(np.nan_to_num(lay.sub_pos), lay.kappa)),
        ride_v=np.where(riding, lay.load_speed[ridden] if ridden.size else 0.0, 0.0),
        ride_t=np.where(riding, lay.load_entry[ridden] if ridden.size else 0.0, 0.0),
        riding=riding,
        mounted=~riding | on,
        two_way=lay.two_way,
        station_phi=np.sin(np.outer(lay.stations, lay.kappa)),
    )


@numba.njit(cache=True, inline="always")
def _mounts(t: float, sy: System) -> tuple[Real, Real]:  # pragma: no cover - compiled
    """Per subsystem at time t: phi_m at its mount and ``v phi_m'`` (v its speed), (J, n)."""
    J, n = sy.sub_pos.size, sy.kappa.size
    phi = np.zeros((J, n))
    vdphi = np.zeros((J, n))
    _mounts_into(t, sy, phi, vdphi)
    return phi, vdphi


@numba.njit(cache=True, inline="always")
def _mounts_into(t: float, sy: System, phi: Real, vdphi: Real) -> None:  # pragma: no cover
    """`_mounts` into `phi` and `vdphi` (J, n)."""
    J, n = sy.sub_pos.size, sy.kappa.size
    phi[:] = 0.0
    vdphi[:] = 0.0
    for j in range(J):
        if not sy.mounted[j]:
            continue
        if not sy.riding[j]:
            phi[j] = sy.sub_phi[j]
            continue
        v = sy.ride_v[j]
        _harmonics(sy.kappa[0] * v * (t - sy.ride_t[j]), phi[j], vdphi[j])
        for m in range(n):
            vdphi[j, m] *= v * sy.kappa[m]


@numba.njit(cache=True, inline="always")
def _harmonics(theta: float, sines: Real, cosines: Real) -> None:  # pragma: no cover
    """``sin((m + 1) theta)`` and ``cos((m + 1) theta)`` for m < len(sines), by the angle-sum
    recurrence (two trigonometric calls, rounding growing as m eps): the mode shapes
    ``sin(kappa_m x)`` and slopes, the wavenumbers being ``(m + 1) kappa_0`` (`system`)."""
    s1, c1 = math.sin(theta), math.cos(theta)
    s, c = s1, c1
    for m in range(sines.size):
        sines[m], cosines[m] = s, c
        s, c = s * c1 + c * s1, c * c1 - s * s1


@numba.njit(cache=True, inline="always")
def _rank(sy: System) -> int:  # pragma: no cover - compiled
    """Rank of ``F(t) - F0``: a column per load, per subsystem, and per mount force two-way."""
    return sy.load_mass.size + sy.sub_pos.size * (2 if sy.two_way else 1)


Scratch = tuple[Real, Real, Real, Real, Real, Real, Real, Real]


@numba.njit(cache=True)
def _scratch(sy: System) -> Scratch:  # pragma: no cover - compiled
    """Work arrays of `_low_rank`: mount shapes and slopes (J, n), two-way mount forces
    (J, N), load shapes and slopes (k, n), the loads' mass matrix, its rows on the state, and
    the identity (k, k)."""
    n, k, J = sy.omega.size, sy.load_mass.size, sy.sub_pos.size
    N = 2 * n + sy.sub_matrix.shape[1] * J
    return (
        np.zeros((J, n)),
        np.zeros((J, n)),
        np.zeros((J if sy.two_way else 0, N)),
        np.zeros((k, n)),
        np.zeros((k, n)),
        np.zeros((k, k)),
        np.zeros((k, N)),
        np.eye(k),
    )


@numba.njit(cache=True, inline="always")
def _low_rank(
    t: float, sy: System, U: Real, W: Real, beta: Real, scratch: Scratch
) -> None:  # pragma: no cover - compiled
    """``F(t) - F0 = U W`` and ``b(t) = U beta`` at time t into zeroed U (N, r), W (r, N) and
    beta (r,), r = `_rank`, with the work arrays of `scratch` (`_scratch`).

    Columns: each load (its contact force on the modal accelerations), each subsystem's base
    input (on its velocity row), and under two-way coupling each mount force on the beam.
    A load's contact force is ``P = S^-1 M (g - phi^T D - 2 v phi'^T q' - v^2 phi''^T q)``,
    D the modal accelerations without the loads and ``S = I + M phi^T (gain / inertia) phi``.
    """
    n, k, J = sy.omega.size, sy.load_mass.size, sy.sub_pos.size
    P = sy.sub_matrix.shape[1]
    N = 2 * n + P * J
    g = sy.gain / sy.inertia
    phi_s, vdphi_s, WF, phi, dphi, S, rows, eye = scratch
    _mounts_into(t, sy, phi_s, vdphi_s)
    for j in range(J):  # base input wy Y + wv Y' on the subsystem's velocity row
        col = k + j
        U[2 * n + P * j + 1, col] = 1.0
        for m in range(n):
            W[col, 2 * m] = sy.sub_in[j, 0] * phi_s[j, m] + sy.sub_in[j, 1] * vdphi_s[j, m]
            W[col, 2 * m + 1] = sy.sub_in[j, 1] * phi_s[j, m]
    # two-way: mount force K1 X + C1 X' - K1 Y - C1 Y' on the beam
    WF[:] = 0.0
    if sy.two_way:
        for j in range(J):
            if not sy.mounted[j]:
                continue
            o = 2 * n + P * j
            K1, C1 = sy.sub_force[j, 0], sy.sub_force[j, 1]
            WF[j, o], WF[j, o + 1] = K1, C1
            for m in range(n):
                WF[j, 2 * m] = -K1 * phi_s[j, m] - C1 * vdphi_s[j, m]
                WF[j, 2 * m + 1] = -C1 * phi_s[j, m]
                U[2 * m + 1, k + J + j] = g * phi_s[j, m]
            W[k + J + j] = WF[j]
    if k == 0:
        return
    for i in range(k):
        _harmonics(sy.kappa[0] * sy.load_v[i] * (t - sy.load_t[i]), phi[i], dphi[i])
        for m in range(n):
            dphi[i, m] *= sy.kappa[m]
    S[:] = eye
    rows[:] = 0.0  # M (phi^T D + 2 v phi'^T q' + v^2 phi''^T q) as rows on the state
    for i in range(k):
        v = sy.load_v[i]
        for i2 in range(k):
            acc = 0.0
            for m in range(n):
                acc += phi[i, m] * phi[i2, m]
            S[i, i2] += sy.inert_mass[i] * g * acc
        for m in range(n):
            w = sy.omega[m]
            rows[i, 2 * m] += (
                phi[i, m] * (-(w**2) / sy.inertia) - v * v * sy.kappa[m] ** 2 * phi[i, m]
            )
            rows[i, 2 * m + 1] += (
                phi[i, m] * (-2.0 * sy.zeta * w / sy.inertia) + 2.0 * v * dphi[i, m]
            )
        if sy.two_way:
            for j in range(J):
                share = 0.0
                for m in range(n):
                    share += phi[i, m] * g * phi_s[j, m]
                for c in range(N):
                    rows[i, c] += share * WF[j, c]
        for c in range(N):
            rows[i, c] *= sy.inert_mass[i]
    Sinv = _solve(S, eye)
    for i in range(k):
        for m in range(n):
            U[2 * m + 1, i] = g * phi[i, m]
        for i2 in range(k):
            beta[i] += Sinv[i, i2] * sy.load_mass[i2] * sy.grav
            for c in range(N):
                W[i, c] -= Sinv[i, i2] * rows[i2, c]


@numba.njit(cache=True)
def _solve(A: Real, B: Real) -> Real:  # pragma: no cover - compiled
    """``A^-1 B`` for a small dense A (a few rows): Gaussian elimination with partial
    pivoting, in place of a LAPACK call whose set-up costs more than the arithmetic."""
    n = A.shape[0]
    M, X = A.copy(), B.copy()
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[p, c]):
                p = i
        if p != c:
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
            for j in range(X.shape[1]):
                X[c, j], X[p, j] = X[p, j], X[c, j]
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            if f != 0.0:
                for j in range(c, n):
                    M[i, j] -= f * M[c, j]
                for j in range(X.shape[1]):
                    X[i, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(X.shape[1]):
            acc = X[c, j]
            for i in range(c + 1, n):
                acc -= M[c, i] * X[i, j]
            X[c, j] = acc / M[c, c]
    return X


@numba.njit(cache=True)
def _block_inverses(
    h: float, sy: System, A: Real
) -> tuple[Real, Real, Real, Real]:  # pragma: no cover - compiled
    """Inverses of ``K = I - h A (x) F0_b`` per block of F0, stage-major: modes (n, 2s, 2s) and
    subsystems (J, P s, P s); and ``K^-1 (h A e_q (x) I)`` per block and stage q, modes
    (n, s, 2s, 2) and subsystems (J, s, P s, P) (P: the subsystems' slot)."""
    s, n, J = A.shape[0], sy.omega.size, sy.sub_matrix.shape[0]
    P = sy.sub_matrix.shape[1]
    modes = np.empty((n, 2 * s, 2 * s))
    F = np.zeros((2, 2))
    for m in range(n):
        F[0, 1] = 1.0
        F[1, 0] = -(sy.omega[m] ** 2) / sy.inertia
        F[1, 1] = -2.0 * sy.zeta * sy.omega[m] / sy.inertia
        M = np.eye(2 * s)
        for st in range(s):
            for q in range(s):
                for a in range(2):
                    for b in range(2):
                        M[2 * st + a, 2 * q + b] -= h * A[st, q] * F[a, b]
        modes[m] = _solve(M, np.eye(2 * s))
    subs = np.empty((J, P * s, P * s))
    for j in range(J):
        M = np.eye(P * s)
        for st in range(s):
            for q in range(s):
                for a in range(P):
                    for b in range(P):
                        M[P * st + a, P * q + b] -= h * A[st, q] * sy.sub_matrix[j, a, b]
        subs[j] = _solve(M, np.eye(P * s))
    # K^-1 (h A e_q (x) I) per block and stage q: K^-1 of a column that enters at stage q only
    cmodes = np.zeros((n, s, 2 * s, 2))
    csubs = np.zeros((J, s, P * s, P))
    for q in range(s):
        for p in range(s):
            w = h * A[p, q]
            for m in range(n):
                for row in range(2 * s):
                    for b in range(2):
                        cmodes[m, q, row, b] += modes[m, row, 2 * p + b] * w
            for j in range(J):
                for row in range(P * s):
                    for b in range(P):
                        csubs[j, q, row, b] += subs[j, row, P * p + b] * w
    return modes, subs, cmodes, csubs


@numba.njit(cache=True)
def _apply(modes: Real, subs: Real, Z: Real, out: Real) -> None:  # pragma: no cover - compiled
    """``out = K^-1 Z`` for stage-stacked Z of shape (s, N) (loops: the blocks are a few rows,
    below the size where a BLAS call pays)."""
    s = Z.shape[0]
    n, J = modes.shape[0], subs.shape[0]
    P = subs.shape[1] // s if J else SUB
    for m in range(n):
        B = modes[m]
        for st in range(s):
            for a in range(2):
                acc = 0.0
                for q in range(s):
                    acc += (
                        B[2 * st + a, 2 * q] * Z[q, 2 * m]
                        + B[2 * st + a, 2 * q + 1] * Z[q, 2 * m + 1]
                    )
                out[st, 2 * m + a] = acc
    for j in range(J):
        o = 2 * n + P * j
        B = subs[j]
        for st in range(s):
            for a in range(P):
                acc = 0.0
                for q in range(s):
                    for b in range(P):
                        acc += B[P * st + a, P * q + b] * Z[q, o + b]
                out[st, o + a] = acc


Work = tuple[Real, Real, Real, Real, Real, Real, Scratch]


@numba.njit(cache=True)
def _work(sy: System, N: int, s: int) -> Work:  # pragma: no cover - compiled
    """The arrays `_step` reuses: stage U, W, beta; right-hand sides and their K^-1; the
    K^-1 of every low-rank column; `_low_rank`'s scratch."""
    r = _rank(sy)
    return (
        np.zeros((s, N, r)),
        np.zeros((s, r, N)),
        np.zeros((s, r)),
        np.empty((s, N)),
        np.empty((s, N)),
        np.zeros((s * r, s, N)),
        _scratch(sy),
    )


@numba.njit(cache=True)
def _step(
    y0: Real,
    t0: float,
    h: float,
    blocks: tuple[Real, Real, Real, Real],
    sy: System,
    gs: Gauss,
    work: Work,
) -> Real:  # pragma: no cover - compiled
    """One collocation step of length h (s) from state y0 at t0 (s): the state at t0 + h.

    The stage equations ``(K - U W) Z = rhs`` are solved by the Woodbury identity, with ``K``
    block-diagonal (`blocks`: `_block_inverses` for this h) and ``U W`` of rank s r; `work`
    holds the arrays every step reuses (`_work`).
    """
    modes, subs, cmodes, csubs = blocks
    Us, Ws, betas, rhs, X0, KU, scratch = work
    A, d = gs.A, gs.d
    n, J = modes.shape[0], subs.shape[0]
    s, N = gs.c.size, y0.size
    P = sy.sub_matrix.shape[1]
    r = _rank(sy)
    Us[:] = 0.0
    Ws[:] = 0.0
    betas[:] = 0.0
    for st in range(s):
        rhs[st] = y0
    for q in range(s):
        U, beta = Us[q], betas[q]
        _low_rank(t0 + gs.c[q] * h, sy, U, Ws[q], beta, scratch)
        for i in range(N):
            b = 0.0
            for j in range(r):
                b += U[i, j] * beta[j]
            if b != 0.0:
                for st in range(s):
                    rhs[st, i] += h * A[st, q] * b
    _apply(modes, subs, rhs, X0)
    y1 = y0.copy()  # y0 + sum_st d_st (Z_st - y0)
    for st in range(s):
        for i in range(N):
            y1[i] += d[st] * (X0[st, i] - y0[i])
    if r > 0:
        R = s * r
        KU[:] = 0.0  # K^-1 of each column of h (A (x) I) blockdiag(U_q)
        lo = np.full(R, N)  # each column's nonzero rows: [lo, hi) (a column touches few
        hi = np.zeros(R, np.int64)  # blocks: the modes, or one subsystem)
        for q in range(s):
            for j in range(r):
                p = q * r + j
                out = KU[p]
                for m in range(n):
                    u0, u1 = Us[q, 2 * m, j], Us[q, 2 * m + 1, j]
                    if u0 == 0.0 and u1 == 0.0:
                        continue
                    lo[p], hi[p] = min(lo[p], 2 * m), max(hi[p], 2 * m + 2)
                    G = cmodes[m, q]
                    for st in range(s):
                        for a in range(2):
                            out[st, 2 * m + a] = G[2 * st + a, 0] * u0 + G[2 * st + a, 1] * u1
                for jj in range(J):
                    o = 2 * n + P * jj
                    if not Us[q, o : o + P, j].any():
                        continue
                    lo[p], hi[p] = min(lo[p], o), max(hi[p], o + P)
                    G = csubs[jj, q]
                    for st in range(s):
                        for a in range(P):
                            acc = 0.0
                            for b in range(P):
                                acc += G[P * st + a, b] * Us[q, o + b, j]
                            out[st, o + a] = acc
        C = np.eye(R)
        wx = np.empty(R)
        for q in range(s):
            for j in range(r):
                row = q * r + j
                acc = 0.0
                for i in range(N):
                    acc += Ws[q, j, i] * X0[q, i]
                wx[row] = acc
                for p in range(R):
                    acc = 0.0
                    for i in range(lo[p], hi[p]):
                        acc += Ws[q, j, i] * KU[p, q, i]
                    C[row, p] -= acc
        alpha = _solve(C, wx.reshape(R, 1))[:, 0]
        for p in range(R):  # Z = X0 + KU alpha, folded into the end's weights
            for st in range(s):
                w = alpha[p] * d[st]
                for i in range(lo[p], hi[p]):
                    y1[i] += w * KU[p, st, i]
    return y1


@numba.njit(cache=True)
def _integrate(
    y0: Real, t0: float, h: float, n_steps: int, sy: System, gs: Gauss
) -> Real:  # pragma: no cover - compiled
    """States at the n_steps + 1 step ends of ``[t0, t0 + n_steps h]`` (s) from y0."""
    blocks = _block_inverses(h, sy, gs.A)
    work = _work(sy, y0.size, gs.c.size)
    out = np.empty((n_steps + 1, y0.size))
    out[0] = y0
    for i in range(n_steps):
        out[i + 1] = _step(out[i], t0 + i * h, h, blocks, sy, gs, work)
    return out


@numba.njit(cache=True)
def _output(y: Real, t: float, sy: System) -> Real:  # pragma: no cover - compiled
    """The output channels (`solver.channels`) of state y at time t (s)."""
    n, J = sy.omega.size, sy.sub_pos.size
    out = np.empty(_channels(sy))
    mid = 0.0
    for m in range(0, n, 2):  # the mode shapes at midspan: sin((m + 1) pi / 2) = +-1, 0
        mid += (1.0 - (m % 4)) * y[2 * m]
    out[0] = mid
    phi, vdphi = _mounts(t, sy)
    P = sy.sub_matrix.shape[1]
    extra = 1 + PER_SUBSYSTEM * J + 2 * sy.station_phi.shape[0]  # strokes past the first
    for j in range(J):
        o = 2 * n + P * j
        Y = 0.0
        Yv = 0.0
        for m in range(n):
            Y += phi[j, m] * y[2 * m]
            Yv += phi[j, m] * y[2 * m + 1] + vdphi[j, m] * y[2 * m]
        acc = sy.sub_in[j, 0] * Y + sy.sub_in[j, 1] * Yv
        for b in range(P):
            acc += sy.sub_matrix[j, 1, b] * y[o + b]
        base = 1 + PER_SUBSYSTEM * j  # QUANTITIES order
        out[base] = y[o]
        out[base + 1] = y[o + 1]
        out[base + 2] = acc
        out[base + 3] = y[o] - Y
        out[base + 4] = y[o + 2] - y[o]
        out[base + 5] = Y
        for i in range(1, sy.sub_absorbers[j]):
            out[extra] = y[o + 2 + 2 * i] - y[o]
            extra += 1
    S = sy.station_phi.shape[0]
    if S:
        qdd = _modal_accelerations(y.reshape((1, y.size)), np.full(1, t), sy)[0]
        base = 1 + PER_SUBSYSTEM * J  # `channels.STATION_QUANTITIES` order
        for k in range(S):
            u = 0.0
            a = 0.0
            for m in range(n):
                u += sy.station_phi[k, m] * y[2 * m]
                a += sy.station_phi[k, m] * qdd[m]
            out[base + 2 * k] = u
            out[base + 2 * k + 1] = a
    return out


@numba.njit(cache=True)
def _channels(sy: System) -> int:  # pragma: no cover - compiled
    """Number of output channels (`solver.channels.count`)."""
    extra = 0
    for a in sy.sub_absorbers:
        extra += max(a - 1, 0)
    return 1 + PER_SUBSYSTEM * sy.sub_pos.size + 2 * sy.station_phi.shape[0] + extra


@numba.njit(cache=True)
def _outputs(states: Real, t: Real, sy: System) -> Real:  # pragma: no cover - compiled
    """Output channels at each step end, shape (channels, steps + 1)."""
    out = np.empty((_channels(sy), t.size))
    for i in range(t.size):
        out[:, i] = _output(states[i], t[i], sy)
    return out


@numba.njit(cache=True)
def _value(
    states: Real, t0: float, h: float, t: float, sy: System, gs: Gauss
) -> Real:  # pragma: no cover - compiled
    """Output channels at time t (s): one collocation step from the step end before it."""
    i = min(max(int((t - t0) / h), 0), states.shape[0] - 1)
    tau = t - (t0 + i * h)
    y = states[i]
    if tau > 1e-14 * max(1.0, abs(t)):
        blocks = _block_inverses(tau, sy, gs.A)
        y = _step(states[i], t0 + i * h, tau, blocks, sy, gs, _work(sy, y.size, gs.c.size))
    return _output(y, t, sy)


@numba.njit(cache=True)
def _dense(
    states: Real, t0: float, h: float, t: Real, sy: System, gs: Gauss
) -> Real:  # pragma: no cover - compiled
    """Output channels at times t (s), shape (channels, T)."""
    out = np.empty((_channels(sy), t.size))
    for i in range(t.size):
        out[:, i] = _value(states, t0, h, t[i], sy, gs)
    return out


@numba.njit(cache=True)
def _brent(
    states: Real, t0: float, h: float, channel: int, lo: float, hi: float, sy: System, gs: Gauss
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Largest |channel| on [lo, hi] (s) and its time: Brent's search (golden sections and
    parabolic steps, as `scipy.optimize.fminbound`), to `REFINE_XTOL` of the bracket."""
    golden = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = lo, hi
    x = w = v = a + golden * (b - a)
    fx = fw = fv = -abs(_value(states, t0, h, x, sy, gs)[channel])
    e = 0.0
    step = 0.0
    xtol = REFINE_XTOL * (hi - lo)
    for _ in range(REFINE_STEPS):
        mid = 0.5 * (a + b)
        tol1 = 1.5e-8 * abs(x) + xtol / 3.0
        tol2 = 2.0 * tol1
        if abs(x - mid) <= tol2 - 0.5 * (b - a):
            break
        parabolic = False
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and q * (a - x) < p < q * (b - x):
                e, step = step, p / q
                parabolic = True
                u = x + step
                if u - a < tol2 or b - u < tol2:
                    step = tol1 if mid >= x else -tol1
        if not parabolic:
            e = (b - x) if x < mid else (a - x)
            step = golden * e
        u = x + (step if abs(step) >= tol1 else (tol1 if step > 0 else -tol1))
        fu = -abs(_value(states, t0, h, u, sy, gs)[channel])
        if fu <= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    return -fx, x


@numba.njit(cache=True)
def _base_rates(states: Real, t: Real, j: int, sy: System) -> Real:  # pragma: no cover
    """Subsystem j's base motion Y and its first two derivatives at each step end, (3, T)."""
    n = sy.omega.size
    out = np.zeros((3, t.size))
    accelerations = _modal_accelerations(states, t, sy)
    for i in range(t.size):
        y = states[i]
        qdd = accelerations[i]
        phi, vdphi = _mounts(t[i], sy)
        v = sy.ride_v[j] if sy.riding[j] else 0.0
        for m in range(n):
            # Y = phi(x) q, x' = v: Y' = phi q' + v phi' q, Y'' = phi q'' + 2v phi' q' + v^2 phi'' q
            out[0, i] += phi[j, m] * y[2 * m]
            out[1, i] += phi[j, m] * y[2 * m + 1] + vdphi[j, m] * y[2 * m]
            out[2, i] += (
                phi[j, m] * qdd[m]
                + 2.0 * vdphi[j, m] * y[2 * m + 1]
                - v * v * sy.kappa[m] ** 2 * phi[j, m] * y[2 * m]
            )
    return out


def base_motions(scn: Scenario, j: int) -> list[tuple[float, float, ExpSum]]:
    """``(start, length, Y)`` windows of subsystem j's base motion under one-way coupling, each
    an exponential sum: exact on the closed-form segments, a matrix-pencil fit of the
    collocation's trace on the others, within `FIT_RTOL` of the peak of |Y| (checked on a grid
    four times as dense as the fit's; a window that misses it is halved, down to `FIT_MIN`
    of a collocation step's count).

    For `optim.twin`, which needs plain exponentials; `solver.batch` uses the trace itself.
    """
    beam = _beam(scn)
    mats, run = beam.mats, beam.run
    trace, y_peak = beam.trace(j, beam.run.level)
    row = channels.channel(j, "beam_deflection")
    ends = np.concatenate([trace.t0, [trace.t0[-1] + trace.h[-1]]])
    scale = max(y_peak, 1e-300)
    out: list[tuple[float, float, ExpSum]] = []
    for k, (t0, _, piece) in enumerate(run.pieces):
        t1 = run.pieces[k + 1][0] if k + 1 < len(run.pieces) else scn.window
        if isinstance(piece, ExpSum):
            out.append((t0, t1 - t0, piece.project(np.eye(piece.channels)[row : row + 1])))
            continue
        width = FIT_WINDOW * 2.0 * np.pi / (COLLOCATION_STEP / step_length(beam.scn, mats))
        todo = list(_windows(t0, t1, width))
        while todo:
            a, b = todo.pop(0)
            fit = _fit(trace, ends, a, b, scale)
            if fit is None:
                if b - a < FIT_MIN * float(trace.h.min()):
                    raise SolverError(
                        "`load_model`: the moving-mass base motion has no exponential-sum fit "
                        f"within {FIT_RTOL:g} on [{a:.6g}, {b:.6g}] s"
                    )
                todo[:0] = [(a, 0.5 * (a + b)), (0.5 * (a + b), b)]
                continue
            out.append((a, b - a, fit))
    return out


#: Relative accuracy (to the peak of |Y|) of a base motion's exponential-sum fit.
FIT_RTOL = 1e-6
#: A fit window spans this many periods of the fastest significant frequency at first.
FIT_WINDOW = 2.0
#: Samples of a fit window; singular values below `FIT_RTOL` / 100 of the largest are noise.
FIT_SAMPLES = 240
#: A window shorter than this many collocation steps is not halved again.
FIT_MIN = 4.0


def _windows(t0: float, t1: float, width: float) -> list[tuple[float, float]]:
    n = max(1, math.ceil((t1 - t0) / width))
    edges = np.linspace(t0, t1, n + 1)
    return list(itertools.pairwise(edges.tolist()))


def _trace_at(trace: Trace, ends: Real, t: Real) -> Real:
    """Y (m) of a trace at global times t (s)."""
    k = np.clip(np.searchsorted(ends, t, side="right") - 1, 0, trace.h.size - 1)
    tau = t - ends[k]
    c = trace.y[k]
    out = c[:, DEGREE].copy()
    for p in range(DEGREE - 1, -1, -1):
        out = out * tau + c[:, p]
    return out


def _fit(trace: Trace, ends: Real, a: float, b: float, scale: float) -> ExpSum | None:
    """Matrix-pencil fit of the trace on [a, b] (s) as an exponential sum in ``t - a``; None
    when it misses `FIT_RTOL` of `scale` on the check grid."""
    t = np.linspace(a, b, FIT_SAMPLES)
    y = _trace_at(trace, ends, t)
    dt = t[1] - t[0]
    L = FIT_SAMPLES // 2
    H = np.lib.stride_tricks.sliding_window_view(y, L + 1)
    _, S, Vh = np.linalg.svd(H, full_matrices=False)
    order = int((S > FIT_RTOL * 1e-2 * S[0]).sum()) if S[0] > 0 else 0
    if order == 0:
        return ExpSum.zero(1)
    V = Vh[:order].T
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:])
    z = z[np.abs(z) > 0]
    s = np.log(z.astype(complex)) / dt
    basis = np.exp(np.outer(t - a, s))
    c = np.linalg.lstsq(basis, y.astype(complex), rcond=None)[0]
    check = np.linspace(a, b, 4 * FIT_SAMPLES)
    fitted = (np.exp(np.outer(check - a, s)) @ c).real
    if not np.isfinite(fitted).all():
        return None
    if np.abs(fitted - _trace_at(trace, ends, check)).max() > FIT_RTOL * scale:
        return None
    # the real signal as Re of one term per conjugate pair (doubled), real exponents once
    keep = s.imag >= 0
    weight = np.where(s.imag > 0, 2.0, 1.0)
    coef = np.where(keep, c * weight, 0.0)[keep]
    return ExpSum(s[keep], np.zeros(int(keep.sum()), np.int64), coef[None, :]).merged()


@numba.njit(cache=True)
def _modal_accelerations(states: Real, t: Real, sy: System) -> Real:  # pragma: no cover
    """``q_m''`` at each step end from the equations of motion, shape (T, n)."""
    n = sy.omega.size
    out = np.empty((t.size, n))
    r, N = _rank(sy), states.shape[1]
    scratch = _scratch(sy)
    for i in range(t.size):
        y = states[i]
        U, W, beta = np.zeros((N, r)), np.zeros((r, N)), np.zeros(r)
        _low_rank(t[i], sy, U, W, beta, scratch)
        wy = W @ y + beta
        for m in range(n):
            acc = -(sy.omega[m] ** 2) * y[2 * m] - 2.0 * sy.zeta * sy.omega[m] * y[2 * m + 1]
            acc /= sy.inertia
            for c in range(wy.size):
                acc += U[2 * m + 1, c] * wy[c]
            out[i, m] = acc
    return out
