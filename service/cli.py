"""The ``dvatune`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from service.errors import describe
from solver import QUANTITIES, Scenario, SimulationResult, simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Series samples drawn in plots.
PLOT_SAMPLES = 4000


class UsageError(Exception):
    """Bad input: reported on stderr with exit status 2."""


def _load_scenario(path: str) -> Scenario:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror}") from exc
    try:
        return Scenario.model_validate_json(text)
    except ValidationError as exc:
        raise UsageError(f"{path}: invalid scenario\n{describe(exc)}") from exc


def peak_table(results: dict[str, SimulationResult]) -> str:
    """A text table of subsystem 0's peaks, one column per labelled result."""
    labels = list(results)
    units = {"velocity": "m/s", "acceleration": "m/s^2"}
    rows = [["quantity", "unit", *labels]]
    rows.append(
        ["midspan_deflection", "m"]
        + [f"{r.beam.midspan_deflection.value:.6g}" for r in results.values()]
    )
    for name in QUANTITIES:
        row = [name, units.get(name, "m")]
        for r in results.values():
            pk = getattr(r.subsystems[0].peaks, name)
            row.append("-" if pk is None else f"{pk.value:.6g} @ {pk.time:.3f} s")
        rows.append(row)
    rows.append(
        ["solver", ""]
        + [f"{r.solver.method}, {r.solver.wall_time * 1e3:.1f} ms" for r in results.values()]
    )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows)


def plot_histories(results: dict[str, SimulationResult], path: str, title: str) -> None:
    """PNG of subsystem 0's displacement and the midspan deflection, one line per result."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, r in results.items():
        assert r.series is not None
        axes[0].plot(r.series.time, r.series.subsystems[0].displacement, label=label)
        axes[1].plot(r.series.time, r.series.midspan_deflection, label=label)
    axes[0].set_ylabel("subsystem displacement X (m)")
    axes[1].set_ylabel("midspan deflection (m)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.invert_yaxis()  # deflections are positive downward
        ax.grid(True, alpha=0.3)
        ax.legend()
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _simulate(args: argparse.Namespace) -> int:
    scn = _load_scenario(args.scenario)
    samples = args.samples if args.samples is not None else (PLOT_SAMPLES if args.plot else 0)
    try:
        res = simulate(scn, samples=samples)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    if args.json:
        print(json.dumps(res.model_dump(mode="json")))
    else:
        print(peak_table({Path(args.scenario).stem: res}))
    if args.plot:
        plot_histories({Path(args.scenario).stem: res}, args.plot, Path(args.scenario).stem)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0


def _demo(args: argparse.Namespace) -> int:
    scn = _load_scenario(str(EXAMPLES / "parametric_10m.json"))
    bare = scn.model_copy(
        update={"subsystems": [s.model_copy(update={"absorber": None}) for s in scn.subsystems]}
    )
    results = {
        "no absorber": simulate(bare, samples=PLOT_SAMPLES),
        "paper absorber": simulate(scn, samples=PLOT_SAMPLES),
    }
    print("Paper parametric case (Hamza et al. 2020, Table 4): subsystem at 10 m")
    print(peak_table(results))
    plot_histories(results, args.plot, "Paper parametric case, subsystem at 10 m")
    print(f"plot written to {args.plot}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``dvatune``."""
    p = argparse.ArgumentParser(prog="dvatune", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="simulate a Scenario JSON file")
    s.add_argument("scenario", help="path to a Scenario JSON file")
    s.add_argument("--samples", type=int, default=None, help="series samples over the window")
    s.add_argument("--plot", default=None, help="write a PNG of the histories here")
    s.add_argument("--json", action="store_true", help="print the SimulationResult as JSON")
    s.set_defaults(func=_simulate)
    d = sub.add_parser("demo", help="the paper's parametric case with and without absorber")
    d.add_argument("--plot", default="dvatune-demo.png", help="PNG output path")
    d.set_defaults(func=_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"dvatune: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
