"""The ``dvatune`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from optim import DesignProblem, DesignResult, optimize
from optim.evaluate import with_absorber
from optim.problem import Method
from service.errors import describe
from solver import QUANTITIES, Scenario, SimulationResult, simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Series samples drawn in plots.
PLOT_SAMPLES = 4000


def unit(quantity: str) -> str:
    """SI unit of a reported quantity."""
    return {"velocity": "m/s", "acceleration": "m/s^2"}.get(quantity, "m")


class UsageError(Exception):
    """Bad input: reported on stderr with exit status 2."""


def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror}") from exc


def _load_scenario(path: str) -> Scenario:
    try:
        return Scenario.model_validate_json(_read(path))
    except ValidationError as exc:
        raise UsageError(f"{path}: invalid scenario\n{describe(exc)}") from exc


def _load_problem(path: str, method: str | None) -> DesignProblem:
    try:
        problem = DesignProblem.model_validate_json(_read(path))
        if method is not None:
            problem = DesignProblem.model_validate({**problem.model_dump(), "method": method})
        return problem
    except ValidationError as exc:
        raise UsageError(f"{path}: invalid design problem\n{describe(exc)}") from exc


def peak_table(results: dict[str, SimulationResult]) -> str:
    """A text table of subsystem 0's peaks, one column per labelled result."""
    labels = list(results)
    rows = [["quantity", "unit", *labels]]
    rows.append(
        ["midspan_deflection", "m"]
        + [f"{r.beam.midspan_deflection.value:.6g}" for r in results.values()]
    )
    for name in QUANTITIES:
        row = [name, unit(name)]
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


def design_table(res: DesignResult) -> str:
    """A text summary of a design result."""
    ab = res.absorber
    rows = [
        ("absorber mass", f"{ab.mass:.6g} kg"),
        ("absorber stiffness", f"{ab.stiffness:.6g} N/m"),
        ("absorber damping", f"{ab.damping:.6g} N s/m"),
        ("objective", f"{res.objective:.6g}"),
        ("no absorber", f"{res.baselines.no_absorber:.6g}"),
        ("Den Hartog (same mass)", f"{res.baselines.den_hartog:.6g}"),
        ("reduction vs no absorber", f"{100 * res.reduction:.2f} %"),
        (
            "reduction vs Den Hartog",
            f"{100 * (1 - res.objective / res.baselines.den_hartog):.2f} %",
        ),
        ("worst absorber stroke", f"{res.absorber_stroke:.6g} m"),
        ("feasible", str(res.feasible)),
        ("method / status", f"{res.method} / {res.status.value}"),
        ("evaluations, wall time", f"{res.evaluations}, {res.wall_time:.2f} s"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)


def plot_design(problem: DesignProblem, res: DesignResult, path: str, title: str) -> None:
    """PNG of the objective history of scenario 0 without absorber, Den Hartog and optimum."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optim.baselines import den_hartog

    j = problem.subsystem
    scn = problem.scenarios[0]
    dh = den_hartog(scn.subsystems[j], res.absorber.mass)
    ab = res.absorber
    cases = {
        "no absorber": None,
        f"Den Hartog ({res.baselines.den_hartog:.4g})": (dh.mass, dh.stiffness, dh.damping),
        f"optimum ({res.objective:.4g})": (ab.mass, ab.stiffness, ab.damping),
    }
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for label, design in cases.items():
        r = simulate(with_absorber(scn, j, design), samples=PLOT_SAMPLES)
        assert r.series is not None
        ax.plot(r.series.time, getattr(r.series.subsystems[j], problem.objective), label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{problem.objective.replace('_', ' ')} ({unit(problem.objective)})")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _optimize(args: argparse.Namespace) -> int:
    problem = _load_problem(args.problem, args.method)
    res = optimize(problem)
    if args.json:
        print(json.dumps(res.model_dump(mode="json")))
    else:
        print(design_table(res))
    if args.plot:
        plot_design(problem, res, args.plot, Path(args.problem).stem)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0


def _main_job(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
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
    plot_histories(results, str(out / "paper_case.png"), "Paper parametric case, 10 m")
    for name in ("parametric_problem", "crane_cab"):
        problem = _load_problem(str(EXAMPLES / f"{name}.json"), None)
        res = optimize(problem)
        print(f"\nOptimised absorber: examples/{name}.json ({problem.objective}, {res.method})")
        print(design_table(res))
        plot_design(problem, res, str(out / f"{name}.png"), name)
    print(f"\nplots written to {out}/")
    return 0


def _serve(args: argparse.Namespace) -> int:
    import os

    import uvicorn

    if args.workers is not None:
        os.environ["DVATUNE_WORKERS"] = str(args.workers)
    uvicorn.run("service.app:create_app", factory=True, host=args.host, port=args.port)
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
    o = sub.add_parser("optimize", help="tune the absorber of a DesignProblem JSON file")
    o.add_argument("problem", help="path to a DesignProblem JSON file")
    o.add_argument("--method", choices=list(Method.__args__), default=None)  # type: ignore[attr-defined]
    o.add_argument("--plot", default=None, help="write a PNG of the histories here")
    o.add_argument("--json", action="store_true", help="print the DesignResult as JSON")
    o.set_defaults(func=_optimize)
    v = sub.add_parser("serve", help="serve the HTTP API with uvicorn")
    v.add_argument("--host", default="127.0.0.1")
    v.add_argument("--port", type=int, default=8000)
    v.add_argument("--workers", type=int, default=None, help="solver processes")
    v.set_defaults(func=_serve)
    d = sub.add_parser("demo", help="the paper's case simulated, then two problems optimised")
    d.add_argument("--out", default="dvatune-demo", help="directory for the PNG plots")
    d.set_defaults(func=_main_job)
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
