"""The time-integration path: `scipy.integrate.solve_ivp` on the modal equations.

It covers every load model and coupling, and is the independent check of the closed form.
Integration restarts at each event (a load entering or leaving) so that no step straddles a
discontinuity of the forcing.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from solver import channels, tolerances
from solver.errors import SolverError
from solver.expsum import Real
from solver.models import Coupling, LoadModel, Scenario
from solver.modes import ModeSet
from solver.system import (
    SubsystemMatrices,
    beam_absorber_matrices,
    events,
    inertia_ratio,
    modes_of,
    on_beam,
    subsystem_matrices,
)
from solver.tolerances import INTEGRATE_CANDIDATES, SAMPLES_PER_PERIOD

#: Contenders per channel and segment the time integration refines (`fold_samples`).
REFERENCE_CANDIDATES = 64
#: Largest number of explicit steps a time integration may need (its time bound).
MAX_STEPS = 5_000_000


@dataclass(frozen=True)
class _Model:
    scn: Scenario
    mats: list[SubsystemMatrices]
    omega: Real
    modes: ModeSet
    offsets: list[int]
    size: int
    fixed: list[Real | None]  # per mount, the mode shapes at its fixed position
    #: (mounts: the subsystems, then the beam absorbers, which act on the beam whatever the
    #: coupling)

    def mount(self, j: int, t: Real, active: list[int]) -> tuple[Real, Real, Real]:
        """Mount position (m), its speed (m/s) and an on-beam mask, for mount j at times t."""
        J = len(self.scn.subsystems)
        pos = self.scn.beam_absorbers[j - J].position if j >= J else self.scn.subsystems[j].mount
        if pos is not None:
            return np.full(t.shape, pos), np.zeros(t.shape), np.ones(t.shape, bool)
        axle = self.scn.riding_axle(self.scn.subsystems[j])
        assert axle is not None
        ld = self.scn.axles[axle]
        x = ld.speed * (t - ld.entry_time)
        return x, np.full(t.shape, ld.speed), np.full(t.shape, axle in active)

    def base(self, j: int, t: Real, y: Real, active: list[int]) -> tuple[Real, Real]:
        """Base motion Y (m) and its rate Y' (m/s) of mount j; y of shape (size, T)."""
        n = self.scn.mode_count
        q, qd = y[:n], y[n : 2 * n]
        fixed = self.fixed[j]
        if fixed is not None:  # its shapes, computed once
            return fixed @ q, fixed @ qd
        x, v, on = self.mount(j, t, active)
        phi, dphi, _ = self.modes.jet(x)
        yb = np.einsum("mt,mt->t", phi, q)
        yv = np.einsum("mt,mt->t", phi, qd) + v * np.einsum("mt,mt->t", dphi, q)
        return np.where(on, yb, 0.0), np.where(on, yv, 0.0)

    def rhs(self, t: float, y: Real, active: list[int]) -> Real:
        """State derivative at time t (s)."""
        scn, n = self.scn, self.scn.mode_count
        q, qd = y[:n], y[n : 2 * n]
        zeta = self.modes.zeta
        gain = 1.0 / self.modes.mass  # per mode, 1/kg
        force = -2.0 * zeta * self.omega * qd - self.omega**2 * q
        mass = np.ones(n)
        matrix = None
        for i in active:
            ld = scn.axles[i]
            x = ld.speed * (t - ld.entry_time)
            phi, dphi, ddphi = (d[:, 0] for d in self.modes.jet(np.array([x])))
            if scn.load_model == LoadModel.moving_mass:
                conv = 2.0 * ld.speed * (dphi @ qd) + ld.speed**2 * (ddphi @ q)
                force += gain * ld.mass * phi * (scn.gravity - conv)
                extra = ld.mass * np.outer(gain * phi, phi)
                matrix = extra if matrix is None else matrix + extra
            else:
                force += gain * ld.mass * scn.gravity * phi
        if scn.load_model == LoadModel.linear_inertia:
            mass *= 1.0 + inertia_ratio(scn, active)
        dy = np.empty_like(y)
        tt = np.array([t])
        for j, (mt, o) in enumerate(zip(self.mats, self.offsets, strict=True)):
            xs = y[o : o + mt.size]
            yb, yv = self.base(j, tt, y[:, None], active)
            dy[o : o + mt.size] = mt.A @ xs + mt.b_y * yb[0] + mt.b_v * yv[0]
            if scn.coupling == Coupling.two_way or j >= len(scn.subsystems):
                pos, _, on = self.mount(j, tt, active)
                if on[0]:
                    f = mt.force_x @ xs - mt.stiffness * yb[0] - mt.damping * yv[0]
                    shape = self.fixed[j]
                    force += gain * f * (self.modes.shapes(pos[0]) if shape is None else shape)
        dy[:n] = qd
        if matrix is None:
            dy[n : 2 * n] = force / mass
        else:
            dy[n : 2 * n] = np.linalg.solve(np.diag(mass) + matrix, force)
        return dy

    def outputs(self, t: Real, y: Real, active: list[int]) -> Real:
        """The output channels (`solver.channels`) at times t; y of shape (size, T)."""
        n = self.scn.mode_count
        mid = self.modes.shapes(self.scn.beam.midspan) @ y[:n]
        rows = [mid[None, :]]
        J = len(self.scn.subsystems)
        for j, (mt, o) in enumerate(zip(self.mats[:J], self.offsets, strict=False)):
            xs = y[o : o + mt.size]
            yb, yv = self.base(j, t, y, active)
            w = mt.outputs @ xs
            acc = (mt.A @ xs)[1] + mt.b_y[1] * yb + mt.b_v[1] * yv
            rows.append(np.stack([w[0], w[1], acc, w[0] - yb, w[2], yb]))
        if self.scn.stations:
            phi = self.modes.shapes(np.asarray(self.scn.stations, float)).T  # (S, n)
            qdd = np.stack(
                [self.rhs(float(ti), y[:, i], active)[n : 2 * n] for i, ti in enumerate(t)], axis=1
            )
            both = np.empty((2 * phi.shape[0], t.size))
            both[0::2], both[1::2] = phi @ y[:n], phi @ qdd  # `channels.STATION_QUANTITIES`
            rows.append(both)
        for j in range(J, len(self.mats)):  # each beam absorber's stroke
            rows.append((y[self.offsets[j]] - self.base(j, t, y, active)[0])[None, :])
        for mt, o in zip(self.mats[:J], self.offsets, strict=False):  # absorbers past the first
            rows.append(mt.outputs[3:] @ y[o : o + mt.size])
        return np.vstack(rows)


def _model(scn: Scenario) -> _Model:
    mats = [subsystem_matrices(s) for s in scn.subsystems]
    mats += [beam_absorber_matrices(a) for a in scn.beam_absorbers]
    offsets, off = [], 2 * scn.mode_count
    for m in mats:
        offsets.append(off)
        off += m.size
    modes = modes_of(scn)
    fixed = [None if s.mount is None else modes.shapes(s.mount) for s in scn.subsystems]
    fixed += [modes.shapes(a.position) for a in scn.beam_absorbers]
    return _Model(scn, mats, modes.omega, modes, offsets, off, fixed)


@dataclass(frozen=True)
class Integrated:
    """Peaks (value, time) per output channel and optional series from the time integration."""

    values: Real
    times: Real
    series: Real | None
    nfev: int


def integrate(
    scn: Scenario,
    samples: int = 0,
    *,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol_scale: float = 1e-12,
    refine: bool = True,
    time_limit: float | None = None,
) -> Integrated:
    """Integrate `scn` over its window; peaks per output channel (see `_Model.outputs`).

    Parameters
    ----------
    samples : int
        Evenly spaced series samples over the window (0: none).
    method, rtol : str, float
        Passed to `solve_ivp`.
    atol_scale : float
        Absolute tolerance relative to the static midspan deflection (m) of the
        heaviest load; velocities scale by the first natural frequency.
    refine : bool
        Refine peaks on the dense output with a bounded scalar search.
    time_limit : float or None
        Wall-time bound, s; beyond it, or beyond the enclosing `deadline`, the
        integration stops with `TimeLimitError`.
    """
    md = _model(scn)
    w_top = max(
        [float(md.omega[-1])] + [float(np.abs(np.linalg.eigvals(m.A)).max()) for m in md.mats]
    )
    steps = w_top * scn.window / 3.0  # an explicit step is stable up to |h lambda| ~ 3
    if steps > MAX_STEPS:
        raise SolverError(
            f"`modes`: time integration would need about {steps:.3g} steps (highest frequency "
            f"{w_top / (2 * np.pi):.3g} Hz over {scn.window:.3g} s), more than {MAX_STEPS:.0e}; "
            "use fewer modes, a shorter duration or a load model with a closed form"
        )
    # the first mode's static modal coordinate under the heaviest load (m for the analytic
    # shapes, where it is within 2 % of the midspan's m g l^3 / (48 E I))
    phi_1 = np.abs(md.modes.shapes(np.linspace(0.0, scn.beam.length, 65))[0]).max()
    weight = max(ld.mass for ld in scn.axles) * scn.gravity
    static = weight * phi_1 / (md.modes.mass[0] * md.omega[0] ** 2)
    atol = np.full(md.size, atol_scale * static)
    atol[scn.mode_count : 2 * scn.mode_count] *= md.omega[0]
    y = np.zeros(md.size)
    t_ev = events(scn)
    end = end_time(time_limit)
    rhs = _bounded(md.rhs, end, scn) if end < math.inf or _STOP.get() else md.rhs
    ch = channels.total(scn)
    values, times = np.zeros(ch), np.zeros(ch)
    t_series = np.linspace(0.0, scn.window, samples) if samples else np.zeros(0)
    series = np.zeros((ch, samples)) if samples else None
    nfev = 0
    w_max = w_top
    for k, (t0, t1) in enumerate(itertools.pairwise(t_ev)):
        if t1 <= t0:
            continue
        active = on_beam(scn, 0.5 * (t0 + t1))
        sol = solve_ivp(
            rhs,
            (t0, t1),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            dense_output=True,
            args=(active,),
        )
        if not sol.success:
            raise RuntimeError(f"time integration failed: {sol.message}")
        nfev += sol.nfev
        n = tolerances.samples(t1 - t0, w_max, SAMPLES_PER_PERIOD)
        tg = np.union1d(np.linspace(t0, t1, n), sol.t)

        def out(tt: Real, sol: object = sol, active: list[int] = active) -> Real:
            return md.outputs(tt, sol.sol(tt), active)  # type: ignore[attr-defined]

        x = np.abs(out(tg))
        _update(values, times, x, tg, out, refine)
        if series is not None:
            last = k == len(t_ev) - 2
            m = (t_series >= t0) & ((t_series < t1) | last)
            if m.any():
                series[:, m] = out(t_series[m])
        y = sol.y[:, -1]
    return Integrated(values, times, series, nfev)


class TimeLimitError(SolverError):
    """A time integration would take longer than its time limit."""


#: Wall-clock end (``time.perf_counter``) that every time integration in this context keeps.
_DEADLINE: ContextVar[float | None] = ContextVar("deadline", default=None)


@contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Within the block, time integrations end by `seconds` from now (or an earlier deadline).

    The optimisers bound a whole search this way, however many simulations it makes.
    """
    end = time.perf_counter() + seconds
    outer = _DEADLINE.get()
    token = _DEADLINE.set(end if outer is None else min(outer, end))
    try:
        yield
    finally:
        _DEADLINE.reset(token)


class StoppedError(TimeLimitError):
    """The simulation was stopped: its caller asked (`stop_when`)."""


#: What every time integration and collocation in this context polls, with the clock, to be
#: stopped early (its caller gone).
_STOP: ContextVar[Callable[[], bool] | None] = ContextVar("stop", default=None)


@contextmanager
def stop_when(asked: Callable[[], bool]) -> Iterator[None]:
    """Within the block, time integrations and collocations raise `StoppedError` once
    `asked()` is true (polled as often as the clock, about every millisecond)."""
    token = _STOP.set(asked)
    try:
        yield
    finally:
        _STOP.reset(token)


def stop_asked() -> bool:
    """Whether the enclosing `stop_when` asks to stop (False outside one)."""
    asked = _STOP.get()
    return asked is not None and asked()


def check_stop() -> None:
    """Raise `StoppedError` when the enclosing `stop_when` asks to stop."""
    if stop_asked():
        raise StoppedError("stopped: the caller asked")


def end_time(time_limit: float | None) -> float:
    """``time.perf_counter()`` value by which a simulation started now must end: the earlier of
    `time_limit` (s) from now and the enclosing `deadline` (inf when neither is set)."""
    ends = [t for t in (_DEADLINE.get(),) if t is not None]
    if time_limit is not None:
        ends.append(time.perf_counter() + time_limit)
    return min(ends, default=math.inf)


def _bounded(
    rhs: Callable[[float, Real, list[int]], Real], end: float, scn: Scenario
) -> Callable[[float, Real, list[int]], Real]:
    """`rhs` that raises `TimeLimitError` once ``time.perf_counter()`` passes `end`."""
    allowed = max(0.0, end - time.perf_counter())

    def bounded(t: float, y: Real, active: list[int]) -> Real:
        check_stop()
        if time.perf_counter() > end:
            raise TimeLimitError(
                f"`modes`: the time integration of this scenario ({scn.load_model}, "
                f"{scn.mode_count} modes over {scn.window:.3g} s) takes longer than the "
                f"{allowed:.3g} s allowed; use fewer modes, a shorter duration or a load model "
                "with a closed form"
            )
        return rhs(t, y, active)

    return bounded


def _update(
    values: Real,
    times: Real,
    x: Real,
    t: Real,
    out: Callable[[Real], Real],
    refine: bool,
) -> None:
    """Fold one segment's sampled |outputs| `x` into the peaks, refining every contender.

    Between samples a lobe can exceed its best sample by ``1 - cos(pi / SAMPLES_PER_PERIOD)``;
    every local maximum within that margin of the best may hold the peak.
    """
    margin = 1.0 - 2.0 * (1.0 - np.cos(np.pi / SAMPLES_PER_PERIOD))

    def bounded(c: int, lo: float, hi: float) -> tuple[float, float]:
        r = minimize_scalar(
            lambda s: -abs(out(np.array([s]))[c, 0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-13 * max(1.0, hi)},
        )
        return -float(r.fun), float(r.x)

    # the reference path refines every contender (a beating, undamped free vibration has
    # dozens of lobes within the margin), up to `REFERENCE_CANDIDATES`
    fold_samples(values, times, x, t, margin, bounded if refine else None, REFERENCE_CANDIDATES)


def fold_samples(
    values: Real,
    times: Real,
    x: Real,
    t: Real,
    margin: float,
    refine: Callable[[int, float, float], tuple[float, float]] | None,
    most: int = INTEGRATE_CANDIDATES,
) -> None:
    """Fold sampled |outputs| `x` (channels, T) at times `t` into the peaks `values`, `times`.

    Every local maximum within `margin` of its channel's best sample may hold the peak: the
    `most` highest are refined by ``refine(channel, lo, hi) -> (value, time)`` on their
    neighbours' bracket (None: the samples stand). A channel whose best sample cannot reach
    its peak so far even by the margin is skipped.
    """
    padded = np.pad(x, ((0, 0), (1, 1)), constant_values=-1.0)
    local = (padded[:, 1:-1] >= padded[:, :-2]) & (padded[:, 1:-1] >= padded[:, 2:])
    for c in range(x.shape[0]):
        top = x[c].max()
        if top == 0.0 or top < values[c] * margin:
            continue
        idx = np.flatnonzero(local[c] & (x[c] >= margin * top))
        for i in idx[np.argsort(x[c, idx])[::-1][:most]]:
            v, tv = x[c, i], t[i]
            lo, hi = t[max(i - 1, 0)], t[min(i + 1, t.size - 1)]
            if refine is not None and v > 0 and hi > lo:
                rv, rt = refine(c, float(lo), float(hi))
                if rv > v:
                    v, tv = rv, rt
            if v > values[c]:
                values[c], times[c] = v, tv
