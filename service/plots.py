"""Figures of dvatune results: histories, convergence, fronts.

matplotlib's object API (no pyplot, no global state): safe without a screen and in threads.

Every function returns a matplotlib `Figure`; `save` writes it as a PNG file and `png` gives
its bytes, for reports that inline their images.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from optim import DesignProblem, DesignResult
from optim.baselines import classical
from optim.evaluate import place, with_absorber
from optim.robust import at_worst
from service.text import unit
from solver import Coupling, Scenario, SimulationResult, closed_form, simulate
from solver.system import modes_of

#: Series samples drawn in history plots.
SAMPLES = 4000


def save(fig: Figure, path: str) -> None:
    """Write `fig` as a PNG file at `path`."""
    fig.savefig(path, dpi=120)


def png(fig: Figure) -> bytes:
    """`fig` as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def histories(results: Mapping[str, SimulationResult], title: str) -> Figure:
    """Subsystem 0's relative displacement X - Y (what an absorber changes), its displacement
    X and the midspan deflection, one line per labelled result."""
    alone = not next(iter(results.values())).subsystems  # the beam alone: its midspan only
    fig = Figure(figsize=(9, 3.5 if alone else 8))
    axes = [fig.subplots()] if alone else list(fig.subplots(3, 1, sharex=True))
    for label, r in results.items():
        assert r.series is not None
        if not alone:
            sub = r.series.subsystems[0]
            axes[0].plot(r.series.time, sub.relative_displacement, label=label)
            axes[1].plot(r.series.time, sub.displacement, label=label)
        axes[-1].plot(r.series.time, r.series.midspan_deflection, label=label)
    if not alone:
        axes[0].set_ylabel("relative displacement X - Y (m)")
        axes[1].set_ylabel("subsystem displacement X (m)")
    axes[-1].set_ylabel("midspan deflection (m)")
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        ax.invert_yaxis()  # deflections are positive downward
        ax.grid(True, alpha=0.3)
        ax.legend()
    axes[0].set_title(title)
    fig.tight_layout()
    return fig


def envelope(res: SimulationResult, title: str) -> Figure:
    """Each peak of a ranged simulation against the ranged input, relative to its worst
    (marked): subsystem 0's quantities and the midspan deflection."""
    env = res.envelope
    assert env is not None
    names = ["beam.midspan_deflection", *(n for n in env.peaks if n.startswith("subsystems[0]."))]
    fig = Figure(figsize=(9, 4.5))
    ax = fig.subplots()
    for name in names:
        curve = np.array(env.peaks[name])
        top = curve.max()
        if top <= 0:
            continue
        line = ax.plot(env.values, curve / top, ".-", ms=3, lw=1, label=f"{name} ({top:.4g})")
        k = int(np.argmax(curve))
        ax.plot([env.values[k]], [1.0], "o", color=line[0].get_color())
    return _finish(
        fig, ax, f"{env.variable} ({env.unit})", "peak / its worst over the range", title
    )


def design(problem: DesignProblem, res: DesignResult, title: str) -> Figure:
    """The objective's history in scenario 0 (with ranges or tolerances: at the worst
    point): without the tuned absorbers, Den Hartog's tuning (same masses), optimum."""
    j = problem.subsystem
    scn = at_worst(problem, res.worst_case)
    tuned = res.absorbers or [res.absorber]
    design = tuple(x for a in tuned for x in (a.mass, a.stiffness, a.damping))
    cases = {
        f"no absorber ({res.baselines.no_absorber:.4g})": None,
        f"Den Hartog ({res.baselines.den_hartog:.4g})": classical(problem, design)["den_hartog"],
        f"optimum ({res.objective:.4g})": design,
    }
    fig = Figure(figsize=(9, 4.5))
    ax = fig.subplots()
    o = problem.objective
    for label, d in cases.items():
        s = place(problem, 0, d) if problem.general else with_absorber(scn, j, d)
        r = simulate(s, samples=SAMPLES)
        assert r.series is not None
        if isinstance(o, str):
            y = getattr(r.series.subsystems[j], o)
        else:
            y = getattr(r.series.stations[o.station], o.quantity)
        ax.plot(r.series.time, y, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{problem.quantity.replace('_', ' ')} ({unit(problem.quantity)})")
    caption = None
    if res.status.value == "no_benefit":  # the reason, below the axes
        title += ": no absorber within the bounds helps"
        caption = "\n".join(textwrap.wrap(res.message.split(" Den Hartog's")[0], 150))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    if caption is not None:
        fig.set_figheight(5.5)
        fig.text(0.01, 0.01, caption, fontsize=7, va="bottom")
        fig.tight_layout(rect=(0.0, 0.14, 1.0, 1.0))
    else:
        fig.tight_layout()
    return fig


def convergence(res: DesignResult, title: str) -> Figure:
    """Best objective so far against evaluations, with both baselines for scale."""
    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    ev = [h.evaluations for h in res.history]
    ax.step(ev, [h.objective for h in res.history], where="post", label="best so far")
    ax.axhline(res.baselines.no_absorber, color="C3", ls="--", label="no absorber")
    ax.axhline(res.baselines.den_hartog, color="C2", ls=":", label="Den Hartog")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("objective")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def detuning(res: DesignResult, title: str) -> Figure:
    """The objective against each stiffness's factor (`DesignResult.detuning`), the optimum's
    own at 1: how sharp the optimum is."""
    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    for variable, label in (
        ("absorber_stiffness", "absorber stiffness"),
        ("subsystem_stiffness", "subsystem stiffness"),
    ):
        points = sorted(
            [(p.factor, p.objective) for p in res.detuning if p.variable == variable]
            + [(1.0, res.objective)]
        )
        ax.plot([f for f, _ in points], [v for _, v in points], "o-", label=label)
    ax.axhline(res.baselines.den_hartog, color="C2", ls=":", label="Den Hartog")
    return _finish(fig, ax, "stiffness factor (-)", "objective", title)


def front(res: DesignResult, title: str) -> Figure:
    """The Pareto front: objective against absorber mass."""
    assert res.front is not None
    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    ax.plot([p.absorber.mass for p in res.front], [p.objective for p in res.front], "o-")
    ax.set_xlabel("absorber mass (kg)")
    ax.set_ylabel("objective")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def mode_shapes(scn: Scenario, count: int = 4) -> Figure:
    """The first `count` mode shapes of the scenario's beam, with its supports marked."""
    modes = modes_of(scn.model_copy(update={"modes": max(count, 1)}))
    x = np.linspace(0.0, scn.beam.length, 801)
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    for m, (shape, w) in enumerate(zip(modes.shapes(x)[:count], modes.omega, strict=False)):
        ax.plot(x, shape, label=f"mode {m + 1}: {w / (2 * np.pi):.3g} Hz")
    supports = [0.0, *modes.breaks.tolist(), scn.beam.length]
    kinds = [scn.beam.supports[0], *["pinned"] * (len(supports) - 2), scn.beam.supports[1]]
    for xs, kind in zip(supports, kinds, strict=True):
        if kind != "free":
            ax.plot([xs], [0.0], "k^" if kind == "pinned" else "ks", markersize=9)
    ax.axhline(0.0, color="k", linewidth=0.5)
    spans = " + ".join(f"{h:g}" for h in scn.beam.span_lengths)
    title = f"Mode shapes: {spans} m, ends {scn.beam.supports[0]} / {scn.beam.supports[1]}"
    ylabel = "mode shape (-, integral of phi^2 = l / 2)"
    return _finish(fig, ax, "position along the beam (m)", ylabel, title)


#: Stations of an envelope plot along the beam (each costs a peak search of the beam's
#: acceleration there, whose highest modes need the finest sampling).
ENVELOPE_STATIONS = 21


def deflection_envelope(problem: DesignProblem, res: DesignResult, title: str) -> Figure:
    """The peak deflection along the beam in scenario 0 (at the worst point of ranges and
    tolerances; at `ENVELOPE_STATIONS` stations), without absorber and with the optimum (one
    line under one-way coupling, where the beam does not feel the subsystem), the
    subsystem's mount marked."""
    j = problem.subsystem
    scn = at_worst(problem, res.worst_case)
    x = np.linspace(0.0, scn.beam.length, ENVELOPE_STATIONS).tolist()
    ab = res.absorber
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    cases: list[tuple[str, tuple[float, float, float] | None]] = [
        ("no absorber", None),
        ("optimum", (ab.mass, ab.stiffness, ab.damping)),
    ]
    if scn.coupling == Coupling.one_way:
        cases = [("the beam (one-way coupling: the same with or without the absorber)", None)]
    for label, d in cases:
        _along(ax, with_absorber(scn, j, d), x, label)
    mount = scn.subsystems[j].mount
    if mount is not None:
        ax.axvline(mount, color="k", linestyle=":", label=f"subsystem {j} at {mount:g} m")
    return _finish(fig, ax, "position along the beam (m)", "peak deflection (mm)", title)


def beam_envelope(scn: Scenario, title: str, stations: int = 11) -> Figure:
    """The peak deflection along the beam of `scn` at `stations` evenly spaced points, with
    the static correction where it applies (`Scenario.static_correction`); mounts marked."""
    x = np.linspace(0.0, scn.beam.length, stations).tolist()
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    label = f"{scn.modes} modes"
    if closed_form.applies(scn) and scn.modal_model is None:
        scn = scn.model_copy(update={"static_correction": True})
        label += " and the static correction"
    _along(ax, scn, x, label)
    for j, sub in enumerate(scn.subsystems):
        if sub.mount is not None:
            ax.axvline(
                sub.mount, color="k", linestyle=":", label=f"subsystem {j} at {sub.mount:g} m"
            )
    return _finish(fig, ax, "position along the beam (m)", "peak deflection (mm)", title)


def _along(ax: Axes, scn: Scenario, x: list[float], label: str) -> None:
    """Plot the peak deflection (mm) of `scn` at stations `x` (m)."""
    case = Scenario.model_validate({**scn.model_dump(), "stations": x})
    r = simulate(case)
    ax.plot(x, [1e3 * s.deflection.value for s in r.beam.stations], "o-", label=label)


def _finish(fig: Figure, ax: Axes, xlabel: str, ylabel: str, title: str) -> Figure:
    """Label, title, grid and legend on `ax`; `fig` laid out."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig
