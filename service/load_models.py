"""How much the load model matters: a design problem tuned under each load model and each
design cross-evaluated under the others, and the mass ratio at which the paper's linear
inertia stops being within `GAP` of the full moving-mass model on a subsystem's response."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from optim import DesignProblem, DesignResult, optimize
from optim.evaluate import evaluate
from service import text
from solver import LoadModel, Scenario, simulate

#: The load models, the full one last.
MODELS = (LoadModel.moving_force, LoadModel.linear_inertia, LoadModel.moving_mass)
#: Relative difference of the bare subsystem's relative-displacement peak beyond which linear
#: inertia is no longer close to the full model.
GAP = 0.05


@dataclass(frozen=True)
class Cross:
    """Designs tuned under each model (`tuned`) and every design's objective under every
    model: ``values[i][j]`` is the design tuned under ``MODELS[i]`` evaluated under
    ``MODELS[j]``; `bare[j]` is the subsystem without absorber under ``MODELS[j]``."""

    tuned: list[DesignResult]
    values: list[list[float]]
    bare: list[float]


def cross(problem: DesignProblem) -> Cross:
    """Tune `problem` under each load model, then evaluate each design under all three."""
    tuned = [optimize(problem.under(m)) for m in MODELS]
    values = [
        [
            evaluate(
                problem.under(m), (r.absorber.mass, r.absorber.stiffness, r.absorber.damping)
            ).objective
            for m in MODELS
        ]
        for r in tuned
    ]
    bare = [evaluate(problem.under(m), None).objective for m in MODELS]
    return Cross(tuned, values, bare)


def cross_table(c: Cross, objective: str) -> str:
    """The 3 x 3 table: rows the model tuned under, columns the model evaluated under."""
    u = text.unit(objective)
    rows = [["tuned under \\ evaluated under", *[m.value for m in MODELS], "absorber"]]
    for m, r, vals in zip(MODELS, c.tuned, c.values, strict=True):
        a = r.absorber
        rows.append(
            [
                m.value,
                *[f"{v:.6g} {u}" for v in vals],
                f"{a.mass:.4g} kg, {a.stiffness:.6g} N/m, {a.damping:.4g} N s/m",
            ]
        )
    rows.append(["no absorber", *[f"{v:.6g} {u}" for v in c.bare], ""])
    return text.table(rows)


def cross_figure(c: Cross, objective: str, title: str) -> Figure:
    """Grouped bars of the 3 x 3 table, with the bare subsystem's values."""
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    x = np.arange(len(MODELS))
    width = 0.2
    labels = [f"tuned under {m.value}" for m in MODELS] + ["no absorber"]
    for i, (label, vals) in enumerate(zip(labels, [*c.values, c.bare], strict=True)):
        ax.bar(x + (i - 1.5) * width, vals, width, label=label)
    ax.set_xticks(x, [f"evaluated under\n{m.value}" for m in MODELS])
    ax.set_ylabel(f"{objective.replace('_', ' ')} ({text.unit(objective)})")
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_ylim(0.0, 1.3 * max(max(c.bare), *(max(v) for v in c.values)))
    ax.legend(fontsize="small", loc="upper center", ncol=2)
    fig.tight_layout()
    return fig


def gap(scn: Scenario, ratio: float) -> float:
    """``linear_inertia / moving_mass - 1`` of the bare subsystem 0's relative displacement
    peak (what an absorber is tuned on) when `scn`'s single load weighs `ratio` times its
    beam, one-way coupled."""
    load = scn.loads[0].model_copy(update={"mass": ratio * scn.beam.total_mass})
    base = scn.without_absorbers().model_copy(update={"loads": [load], "coupling": "one_way"})
    peaks = [
        simulate(base.model_copy(update={"load_model": m}))
        .subsystems[0]
        .peaks.relative_displacement.value
        for m in (LoadModel.linear_inertia, LoadModel.moving_mass)
    ]
    return peaks[0] / peaks[1] - 1.0


def threshold(scn: Scenario, lo: float = 0.01, hi: float = 10.0, steps: int = 16) -> float | None:
    """The smallest mass ratio (loads / beam) in [lo, hi] at which linear inertia's `gap` from
    the full model exceeds `GAP`: a log-spaced scan, then bisection in log scale to 1 %; None
    when it stays within `GAP` up to `hi`."""
    grid = np.geomspace(lo, hi, steps)
    far = [abs(gap(scn, r)) > GAP for r in grid]
    if not any(far):
        return None
    k = far.index(True)
    if k == 0:
        return float(grid[0])
    a, b = float(grid[k - 1]), float(grid[k])
    while b / a > 1.01:
        m = float(np.sqrt(a * b))
        a, b = (a, m) if abs(gap(scn, m)) > GAP else (m, b)
    return b
