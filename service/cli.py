"""The ``dvatune`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from optim import DesignProblem, DesignResult, optimize
from optim.problem import Method
from service import plots, text
from service.errors import describe
from service.plots import unit
from solver import QUANTITIES, Scenario, SimulationResult, simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


#: Exit statuses of ``dvatune batch``: a problem failed; an objective regressed.
EXIT_FAILED, EXIT_REGRESSION = 1, 3


class UsageError(Exception):
    """Bad input: reported on stderr with exit status 2."""


def _positive(arg: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(arg)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {arg!r}")
    return value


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
    return text.table(rows)


def _simulate(args: argparse.Namespace) -> int:
    scn = _load_scenario(args.scenario)
    samples = args.samples if args.samples is not None else (plots.SAMPLES if args.plot else 0)
    try:
        res = simulate(scn, samples=samples)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    if args.json:
        print(json.dumps(res.model_dump(mode="json")))
    else:
        print(peak_table({Path(args.scenario).stem: res}))
    if args.plot:
        name = Path(args.scenario).stem
        plots.save(plots.histories({name: res}, name), args.plot)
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


def _optimize(args: argparse.Namespace) -> int:
    problem = _load_problem(args.problem, args.method)
    res = optimize(problem)
    if args.json:
        print(json.dumps(res.model_dump(mode="json")))
    else:
        print(design_table(res))
    if args.plot:
        plots.save(plots.design(problem, res, Path(args.problem).stem), args.plot)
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
        "no absorber": simulate(bare, samples=plots.SAMPLES),
        "paper absorber": simulate(scn, samples=plots.SAMPLES),
    }
    print("Paper parametric case (Hamza et al. 2020, Table 4): subsystem at 10 m")
    print(peak_table(results))
    plots.save(plots.histories(results, "Paper parametric case, 10 m"), str(out / "paper_case.png"))
    for name in ("parametric_problem", "crane_cab"):
        problem = _load_problem(str(EXAMPLES / f"{name}.json"), None)
        res = optimize(problem)
        print(f"\nOptimised absorber: examples/{name}.json ({problem.objective}, {res.method})")
        print(design_table(res))
        plots.save(plots.design(problem, res, name), str(out / f"{name}.png"))
    print(f"\nplots written to {out}/")
    return 0


def _batch(args: argparse.Namespace) -> int:
    from service import batch, report
    from service.settings import Settings
    from service.store import JobStore

    try:
        entries = batch.load_catalogue(Path(args.input))
    except batch.CatalogueError as exc:
        raise UsageError(str(exc)) from exc
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    previous = batch.read_records(out / "results.jsonl")
    settings = Settings()
    store = JobStore(args.storage or settings.database_url)
    executor = (
        batch.dask_executor(args.scheduler)
        if args.scheduler
        else batch.local_executor(args.workers or os.cpu_count() or 1)
    )
    try:
        with executor as ex:
            with batch.progress(len(entries)) as echo:
                records = batch.run(
                    entries,
                    ex,
                    store,
                    shards=args.shards,
                    echo=echo,
                    lease=settings.job_lease,
                    force=args.force,
                )
            images = batch.draw(entries, records, ex)
    finally:
        store.close()
    report.write(out, records, previous, images)
    print(report.summary_table(records, previous))
    failed = sum(r.state == "failed" for r in records)
    worse = [r.name for r in records if batch.worsened(r, previous.get(r.name))]
    print(
        f"{len(records) - failed} of {len(records)} problems succeeded; "
        f"results.jsonl, summary.csv and report.html written to {out}/",
        file=sys.stderr,
    )
    if failed:
        return EXIT_FAILED
    if worse:
        print(
            f"dvatune: {len(worse)} objectives got worse than the previous run by more than "
            f"{100 * batch.WORSE:g} %: {', '.join(worse)}",
            file=sys.stderr,
        )
        return EXIT_REGRESSION
    return 0


def _paper(args: argparse.Namespace) -> int:
    from service import paper

    out = Path(args.out)
    values = paper.reproduce(out)
    print(paper.table(values))
    print(f"\nfigures, values.csv and paper.html written to {out}/", file=sys.stderr)
    return 0


def _serve(args: argparse.Namespace) -> int:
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
    b = sub.add_parser(
        "batch",
        help="re-tune a catalogue of design problems (resumable; results in the job store)",
        description=(
            "Re-tune a catalogue of design problems. Exit status: 0 when every problem "
            f"succeeded, {EXIT_FAILED} when one failed, {EXIT_REGRESSION} when none failed but "
            "an objective got worse than the previous run in --out (cron and CI see both)."
        ),
    )
    b.add_argument("input", help="directory of DesignProblem JSON files, or a JSONL file")
    b.add_argument("--out", required=True, help="directory for results, summary and report")
    where = b.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive, default=None, help="local worker processes")
    where.add_argument("--scheduler", default=None, help="address of a Dask scheduler")
    b.add_argument("--storage", default=None, help="job store URL (default: DVATUNE_DATABASE_URL)")
    b.add_argument(
        "--force",
        action="store_true",
        help="solve every problem again, even those with a reusable result in the store",
    )
    b.add_argument(
        "--shards",
        type=_positive,
        default=1,
        help="tasks sharing one optuna study per optuna/auto problem",
    )
    b.set_defaults(func=_batch)
    pp = sub.add_parser("paper", help="reproduce the source paper's table and figures")
    pp.add_argument("--out", default="dvatune-paper", help="directory for figures and tables")
    pp.set_defaults(func=_paper)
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
