"""``dvatune paper``: the source paper's results, reproduced beside its printed values.

Hamza et al., "Predesign of a flexible multibody system ...", Mechanics & Industry 21, 604
(2020). Table 2 and Figs. 6-11 are recomputed from ``examples/`` and written as PNG files, a
CSV of every printed value against ours, and ``paper.html`` showing it all. Then beyond the
paper: its cases under the three load models side by side, and one-way against two-way
coupling, so that one sees how much the paper's approximations matter.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jinja2
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from optim import DesignProblem
from service import load_models, plots, text
from solver import Scenario, SimulationResult, simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Series samples of every history drawn.
SAMPLES = 3000
#: Modes of the load-model comparison (as in earlier reproductions, to compare with them): the
#: midspan peak under `linear_inertia` moves by 0.07 % from 5 to 20 modes, far less than the
#: differences the comparison shows.
MODEL_MODES = 5


def example(name: str, **update: Any) -> Scenario:
    """A scenario of ``examples/`` with top-level fields replaced (and validated)."""
    body = json.loads((EXAMPLES / f"{name}.json").read_text())
    return Scenario.model_validate({**body, **update})


def with_load(scn: Scenario, **update: float) -> Scenario:
    """`scn` with its single load's fields replaced; the window stays the transit."""
    loads = [scn.loads[0].model_copy(update=update)]
    return Scenario.model_validate({**scn.model_dump(), "loads": [ld.model_dump() for ld in loads]})


@dataclass(frozen=True)
class Value:
    """One printed value of the paper against ours."""

    what: str
    ours: float
    paper: float | None
    unit: str
    source: str

    @property
    def difference(self) -> float | None:
        """Relative difference of ours from the paper's."""
        return None if self.paper is None else self.ours / self.paper - 1.0


def _position(r: SimulationResult, scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Midspan deflection (m) against the load's position (m) while it is on the beam."""
    assert r.series is not None
    t = np.array(r.series.time)
    ld = scn.axles[0]
    x = ld.speed * (t - ld.entry_time)
    on = (x >= 0) & (x <= scn.beam.length)
    return x[on], np.array(r.series.midspan_deflection)[on]


def _finish(fig: Figure, ax: Axes, title: str, xlabel: str, ylabel: str, path: Path) -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _figure(width: float = 8.0, height: float = 4.0) -> tuple[Figure, Axes]:
    fig = Figure(figsize=(width, height))
    return fig, fig.subplots()


def reproduce(out: Path) -> list[Value]:
    """Recompute the paper's table and figures into `out`; the values compared."""
    out.mkdir(parents=True, exist_ok=True)
    values: list[Value] = []
    src = "Hamza et al. 2020"

    # Table 2: natural frequencies of the Table 1 test beam
    freqs = simulate(example("table2_beam")).beam.natural_frequencies
    printed = {
        "analytical (Dymola)": [0.933, 3.7322, 8.397],
        "FEM (Esen 2011)": [0.933, 3.7319, 8.3959],
    }
    for col, hz in printed.items():
        for m, f in enumerate(hz):
            values.append(
                Value(f"Table 2, mode {m + 1}, {col}", freqs[m], f, "Hz", f"{src}, Table 2")
            )

    # Fig. 6: the bridge crane of Table 3, midspan history
    crane = example("table3_crane")
    r = simulate(crane.without_absorbers(), samples=SAMPLES)
    assert r.series is not None
    fig, ax = _figure()
    ax.plot(r.series.time, r.series.midspan_deflection)
    ax.invert_yaxis()
    _finish(
        fig,
        ax,
        "Fig. 6: crane girder (Table 3), 100 t at 2 m/s",
        "time (s)",
        "midspan deflection (m)",
        out / "fig6_crane_midspan.png",
    )
    values.append(
        Value(
            "Fig. 6, crane midspan peak",
            r.beam.midspan_deflection.value,
            None,
            "m",
            f"{src}, Fig. 6 (plotted, no value printed)",
        )
    )

    # Figs. 7 and 8: subsystem displacement with and without the Table 4 absorber (as the
    # paper plots it), beside the relative displacement X - Y, the quantity the absorber
    # changes (the displacement follows the beam: the absorber changes it invisibly)
    fig8 = Figure(figsize=(11, 6))
    grid = fig8.subplots(2, 2, sharex=True)
    for row, pos in zip(grid, (5, 10), strict=True):
        scn = example(f"parametric_{pos}m")
        for label, s in (("no absorber", scn.without_absorbers()), ("Table 4 absorber", scn)):
            res = simulate(s, samples=SAMPLES)
            assert res.series is not None
            for ax8, q in zip(row, ("displacement", "relative_displacement"), strict=True):
                peak = getattr(res.subsystems[0].peaks, q).value
                ax8.plot(
                    res.series.time,
                    getattr(res.series.subsystems[0], q),
                    label=f"{label} (max {peak:.5g} m)",
                )
                values.append(
                    Value(
                        f"Fig. 7/8, max subsystem {q.replace('_', ' ')} at {pos} m, {label}",
                        peak,
                        None,
                        "m",
                        f"{src}, Figs. 7-8 (plotted)"
                        if q == "displacement"
                        else "beyond the paper (the quantity the absorber changes)",
                    )
                )
        for ax8, name in zip(row, ("X", "X - Y"), strict=True):
            ax8.invert_yaxis()
            ax8.set_ylabel(f"{name} at {pos} m (m)")
            ax8.grid(True, alpha=0.3)
            ax8.legend()
    grid[0][0].set_title("Figs. 7-8: subsystem displacement X")
    grid[0][1].set_title("relative displacement X - Y (what the absorber changes)")
    for ax8 in grid[1]:
        ax8.set_xlabel("time (s)")
    fig8.tight_layout()
    fig8.savefig(out / "fig7_8_subsystem_absorber.png", dpi=110)

    # Fig. 9: midspan deflection against load position
    par = example("parametric_10m")
    r = simulate(par, samples=SAMPLES)
    x, w = _position(r, par)
    fig, ax = _figure()
    ax.plot(x, w, label=f"dvatune (max {r.beam.midspan_deflection.value:.5g} m)")
    ax.axhline(0.012, color="C3", ls="--", label="paper: 0.012 m")
    ax.invert_yaxis()
    _finish(
        fig,
        ax,
        "Fig. 9: midspan deflection, 10 t at 4 m/s",
        "load position (m)",
        "midspan deflection (m)",
        out / "fig9_deflection_vs_position.png",
    )
    values.append(
        Value(
            "Fig. 9, max midspan deflection",
            r.beam.midspan_deflection.value,
            0.012,
            "m",
            f"{src}, Fig. 9",
        )
    )

    # Figs. 10 and 11: speeds and load masses
    for fig_no, name, field, levels, unit, fmt in (
        ("Fig. 10", "fig10_speeds", "speed", (2.0, 4.0, 8.0, 16.0), "m/s", "{:g} m/s"),
        ("Fig. 11", "fig11_load_masses", "mass", (5e3, 10e3, 20e3, 40e3), "kg", "{:g} t"),
    ):
        fig, ax = _figure()
        for level in levels:
            s = with_load(par, **{field: level})
            res = simulate(s, samples=SAMPLES)
            xs, ws = _position(res, s)
            label = fmt.format(level / 1000 if field == "mass" else level)
            ax.plot(xs, ws, label=f"{label} (max {res.beam.midspan_deflection.value:.4g} m)")
            values.append(
                Value(
                    f"{fig_no}, max midspan deflection, {field} {level:g} {unit}",
                    res.beam.midspan_deflection.value,
                    None,
                    "m",
                    f"{src}, {fig_no} (plotted)",
                )
            )
        ax.invert_yaxis()
        title = f"{fig_no}: load {'masses' if field == 'mass' else 'speeds'}"
        _finish(fig, ax, title, "load position (m)", "midspan deflection (m)", out / f"{name}.png")

    # Beyond the paper: load models, then coupling
    fig = Figure(figsize=(8, 6))
    axes = fig.subplots(2, 1, sharex=True)
    for model in ("moving_force", "linear_inertia", "moving_mass"):
        s = example("parametric_10m", load_model=model, modes=MODEL_MODES)
        res = simulate(s, samples=SAMPLES)
        assert res.series is not None
        pk = res.subsystems[0].peaks
        axes[0].plot(
            res.series.time, res.series.midspan_deflection, label=f"{model} ({res.solver.method})"
        )
        axes[1].plot(res.series.time, res.series.subsystems[0].displacement, label=model)
        values.append(
            Value(
                f"Load model {model}: max midspan deflection ({MODEL_MODES} modes)",
                res.beam.midspan_deflection.value,
                None,
                "m",
                "beyond the paper",
            )
        )
        values.append(
            Value(
                f"Load model {model}: max subsystem displacement ({MODEL_MODES} modes)",
                pk.displacement.value,
                None,
                "m",
                "beyond the paper",
            )
        )
    axes[0].set_title("Beyond the paper: the three load models (parametric case, 10 m)")
    axes[0].set_ylabel("midspan deflection (m)")
    axes[1].set_ylabel("subsystem X (m)")
    axes[1].set_xlabel("time (s)")
    for a in axes:
        a.invert_yaxis()
        a.grid(True, alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(out / "load_models.png", dpi=110)

    fig, ax = _figure()
    for case, scn in (("parametric, 10 m", par), ("crane cab, 15 m", _crane_cab())):
        for coupling in ("one_way", "two_way"):
            s = Scenario.model_validate({**scn.model_dump(), "coupling": coupling})
            res = simulate(s, samples=SAMPLES)
            assert res.series is not None
            if case.startswith("crane"):
                ax.plot(
                    res.series.time, res.series.subsystems[0].relative_displacement, label=coupling
                )
            for q in ("displacement", "relative_displacement"):
                values.append(
                    Value(
                        f"Coupling {coupling}, {case}: max subsystem {q.replace('_', ' ')}",
                        getattr(res.subsystems[0].peaks, q).value,
                        None,
                        "m",
                        "beyond the paper",
                    )
                )
    _finish(
        fig,
        ax,
        "Beyond the paper: one-way against two-way coupling (crane cab)",
        "time (s)",
        "cab relative displacement (m)",
        out / "coupling.png",
    )

    values += _load_model_study(out)
    values += _structures_study(out)
    _write(out, values)
    return values


#: The paper's beams, each with its own subsystem, for the mass ratio where linear inertia
#: parts from the full model (8 modes: the threshold moves by under 1 % beyond on two of
#: them, by 8 % on the light test beam).
BEAMS = {
    "Table 1 test beam": "table2_beam",
    "parametric beam": "parametric_10m",
    "Table 3 crane girder": "table3_crane",
}
THRESHOLD_MODES = 8


def _load_model_study(out: Path) -> list[Value]:
    """The crane cab tuned under each load model and cross-evaluated (a 3 x 3 table and a
    figure), and per beam of the paper the mass ratio beyond which linear inertia's
    subsystem response differs from the full model's by more than 5 %."""
    crane_problem = DesignProblem.model_validate_json((EXAMPLES / "crane_cab.json").read_text())
    study = load_models.cross(crane_problem)
    objective = crane_problem.quantity
    fig = load_models.cross_figure(
        study, objective, "Crane cab: tuned and evaluated per load model"
    )
    fig.savefig(out / "load_model_cross.png", dpi=110)
    values = []
    for tuned, row, vals in zip(load_models.MODELS, study.tuned, study.values, strict=True):
        for evaluated, v in zip(load_models.MODELS, vals, strict=True):
            values.append(
                Value(
                    f"Crane cab tuned under {tuned.value}, evaluated under {evaluated.value}",
                    v,
                    None,
                    text.unit(objective),
                    f"beyond the paper ({row.method})",
                )
            )
    for label, name in BEAMS.items():
        ratio = load_models.threshold(example(name, modes=THRESHOLD_MODES), lo=1e-3)
        values.append(
            Value(
                f"{label}: load mass ratio beyond which linear inertia is off by > 5 %",
                float("nan") if ratio is None else ratio,
                None,
                "-",
                "beyond the paper (bare subsystem's relative displacement)",
            )
        )
    return values


#: Beyond one pinned span: example name, what it is, and the exact first natural frequency
#: as a multiple of ``sqrt(EI / (rho A)) / (2 pi l^2)`` (l: a span), with its source.
STRUCTURES = {
    "runway_two_spans": (
        "crane runway, two 20 m spans",
        np.pi**2,
        "exact: two equal pinned spans, first mode antisymmetric, beta l = pi (Blevins, "
        "Formulas for Natural Frequency and Mode Shape, 1979, Table 8-1)",
    ),
    "clamped_portal": (
        "clamped 6 m portal",
        4.730040744862704**2,
        "exact: clamped-clamped, cos x cosh x = 1, beta l = 4.730041 (Blevins, Table 8-1)",
    ),
}
#: Modes of the converged reference the static correction's 20 modes are compared with.
CONVERGED_MODES = 160


def _structures_study(out: Path) -> list[Value]:
    """The demo's structures beyond one pinned span, without absorber: the first frequency
    against the exact characteristic equation, the subsystem's peak relative displacement
    with 20 modes (plain and with the static correction) against `CONVERGED_MODES`, the
    mode shapes and the peak deflection along the beam."""
    values = []
    for name, (what, factor, source) in STRUCTURES.items():
        body = json.loads((EXAMPLES / f"{name}.json").read_text())
        scn = Scenario.model_validate(body["scenarios"][0]).without_absorbers()
        b = scn.beam
        span = max(b.span_lengths)
        root = factor * np.sqrt(b.youngs_modulus * b.second_moment_of_area / b.mass_per_length)
        exact = float(root / (2 * np.pi * span**2))
        freq = simulate(scn).beam.natural_frequencies[0]
        values.append(Value(f"{what}: first natural frequency", freq, exact, "Hz", source))
        reference = simulate(scn.model_copy(update={"modes": CONVERGED_MODES}))
        want = reference.subsystems[0].peaks.relative_displacement.value
        for label, corrected in (("20 modes", False), ("20 modes, static correction", True)):
            case = scn.model_copy(update={"static_correction": corrected})
            got = simulate(case).subsystems[0].peaks.relative_displacement.value
            values.append(
                Value(f"{what}, no absorber: subsystem relative displacement, {label}", got,
                      want, "m", f"{CONVERGED_MODES} modes without the correction (converged)")
            )  # fmt: skip
        plots.save(plots.mode_shapes(scn), str(out / f"{name}_modes.png"))
        plots.save(
            plots.beam_envelope(scn, f"{what}: peak deflection along the beam, no absorber"),
            str(out / f"{name}_envelope.png"),
        )
    return values


def _crane_cab() -> Scenario:
    body = json.loads((EXAMPLES / "crane_cab.json").read_text())
    return Scenario.model_validate(body["scenarios"][0])


_PAGE = jinja2.Environment(autoescape=True).from_string(
    """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>dvatune: the paper reproduced</title>
<style>body { font-family: system-ui, sans-serif; margin: 2em; }
table { border-collapse: collapse; } td, th { border: 1px solid #ccc; padding: 0.2em 0.5em; }
td.n { text-align: right; } img { max-width: 100%; }</style></head><body>
<h1>Hamza et al. (2020) reproduced by dvatune</h1>
<table><tr><th>value</th><th>dvatune</th><th>paper</th><th>difference</th><th>source</th></tr>
{% for v in values %}<tr><td>{{ v.what }}</td>
<td class="n">{{ "%.6g"|format(v.ours) }} {{ v.unit }}</td>
<td class="n">{{ "" if v.paper is none else "%g"|format(v.paper) }}</td>
<td class="n">{{ "" if v.difference is none else "%+.2f %%"|format(100 * v.difference) }}</td>
<td>{{ v.source }}</td></tr>{% endfor %}</table>
{% for f in figures %}<figure><img src="{{ f }}" alt="{{ f }}"></figure>{% endfor %}
</body></html>
"""
)

FIGURES = [
    "fig6_crane_midspan.png",
    "fig7_8_subsystem_absorber.png",
    "fig9_deflection_vs_position.png",
    "fig10_speeds.png",
    "fig11_load_masses.png",
    "load_models.png",
    "coupling.png",
    "load_model_cross.png",
    *(f"{name}_{kind}.png" for name in STRUCTURES for kind in ("modes", "envelope")),
]


def _write(out: Path, values: list[Value]) -> None:
    with (out / "values.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["value", "dvatune", "paper", "relative_difference", "unit", "source"])
        for v in values:
            w.writerow(
                [
                    v.what,
                    repr(v.ours),
                    "" if v.paper is None else v.paper,
                    "" if v.difference is None else repr(v.difference),
                    v.unit,
                    v.source,
                ]
            )
    (out / "paper.html").write_text(_PAGE.render(values=values, figures=FIGURES))


def table(values: list[Value]) -> str:
    """A text table of the values for the terminal."""
    rows = [["value", "dvatune", "paper", "difference"]]
    for v in values:
        rows.append(
            [
                v.what,
                f"{v.ours:.6g} {v.unit}",
                "" if v.paper is None else f"{v.paper:g}",
                "" if v.difference is None else f"{100 * v.difference:+.2f} %",
            ]
        )
    return text.table(rows)
