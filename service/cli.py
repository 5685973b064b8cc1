"""The ``dvatune`` command line."""

from __future__ import annotations

import argparse
import json
import math
import os
import secrets
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, get_args

from pydantic import ValidationError

from optim.problem import DesignProblem, DesignResult, Method
from service import text
from service.fields import describe
from solver import __version__
from solver.channels import STATION_QUANTITIES
from solver.models import QUANTITIES, Peak, Scenario, SimulationResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# the solver, the optimisers and matplotlib load in the commands that use them: `--help`
# and bad input answer at once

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
    """The text of `path`; ``-`` reads standard input."""
    if path == "-":
        return sys.stdin.read()
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror}") from exc


def _stem(path: str) -> str:
    return "stdin" if path == "-" else Path(path).stem


def _save(fig: Figure, path: str) -> None:
    """Write a plot, making its folder; a path that cannot be written is bad input."""
    from service import plots

    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        plots.save(fig, path)
    except OSError as exc:
        raise UsageError(f"--plot {path}: {exc.strerror or exc}") from exc
    print(f"plot written to {path}", file=sys.stderr)


def _load_scenario(path: str) -> Scenario:
    try:
        return Scenario.model_validate_json(_read(path))
    except ValidationError as exc:
        raise UsageError(f"{path}: invalid scenario\n{describe(exc)}") from exc


def _load_problem(path: str, **update: object) -> DesignProblem:
    """The design problem in `path`, with the options given on the command line applied."""
    try:
        problem = DesignProblem.model_validate_json(_read(path))
        given = {k: v for k, v in update.items() if v is not None}
        if given:
            problem = DesignProblem.model_validate({**problem.model_dump(), **given})
        return problem
    except ValidationError as exc:
        raise UsageError(f"{path}: invalid design problem\n{describe(exc)}") from exc


def peak_table(results: dict[str, SimulationResult]) -> str:
    """A text table of subsystem 0's peaks (when there is one), each station's and each beam
    absorber's stroke, one column per labelled result."""
    labels = list(results)
    first = next(iter(results.values()))
    rows = [["quantity", "unit", *labels]]
    rows.append(
        ["midspan_deflection", "m"]
        + [f"{r.beam.midspan_deflection.value:.6g}" for r in results.values()]
    )

    unit = "" if first.envelope is None else first.envelope.unit

    def cell(pk: Peak | None) -> str:
        if pk is None:
            return "-"
        where = "" if pk.at is None else f", at {pk.at:.6g} {unit}"
        return f"{pk.value:.6g} @ {pk.time:.3f} s{where}"

    for name in QUANTITIES if first.subsystems else ():
        rows.append(
            [name, text.unit(name)]
            + [cell(getattr(r.subsystems[0].peaks, name)) for r in results.values()]
        )
    more = first.subsystems[0].absorbers if first.subsystems else []
    for i in range(1, len(more)):  # (the first's is absorber_stroke)
        rows.append(
            [f"absorbers[{i}] stroke", "m"]
            + [cell(r.subsystems[0].absorbers[i].stroke) for r in results.values()]
        )
    for k, st in enumerate(first.beam.stations):
        for name in STATION_QUANTITIES:
            rows.append(
                [f"stations[{k}] ({st.position:g} m) {name}", text.unit(name)]
                + [cell(getattr(r.beam.stations[k], name)) for r in results.values()]
            )
    for i, tmd in enumerate(first.beam_absorbers):
        rows.append(
            [f"beam_absorbers[{i}] ({tmd.position:g} m) stroke", "m"]
            + [cell(r.beam_absorbers[i].stroke) for r in results.values()]
        )
    rows.append(
        ["solver", ""]
        + [f"{r.solver.method}, {r.solver.wall_time * 1e3:.1f} ms" for r in results.values()]
    )
    for label, r in results.items():
        if r.envelope is not None:
            env = r.envelope
            rows.append(
                [f"{label}: worst over {env.variable}", ""]
                + [f"[{env.min:g}, {env.max:g}], {len(env.values)} points"]
                + [""] * (len(labels) - 1)
            )
    return text.table(rows)


def _simulate(args: argparse.Namespace) -> int:
    from service import plots
    from solver import simulate

    scn = _load_scenario(args.scenario)
    ranged = bool(scn.ranges)  # an envelope: no series, its plot is the envelope's
    samples = args.samples if args.samples is not None else (plots.SAMPLES if args.plot else 0)
    samples = 0 if ranged and args.samples is None else samples
    try:
        res = simulate(scn, samples=samples)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    if args.json:
        print(json.dumps(res.model_dump(mode="json")))
    else:
        print(peak_table({_stem(args.scenario): res}))
    if args.plot:
        name = _stem(args.scenario)
        fig = plots.envelope(res, name) if ranged else plots.histories({name: res}, name)
        _save(fig, args.plot)
    return 0


def _detuning_rows(res: DesignResult) -> list[tuple[str, str]]:
    """One row per detuned stiffness: the objective at each factor, relative to the optimum."""
    rows = []
    for variable, label in (
        ("absorber_stiffness", "absorber"),
        ("subsystem_stiffness", "subsystem"),
    ):
        points = [p for p in res.detuning if p.variable == variable]
        if points:
            cells = "  ".join(
                f"x{p.factor:g}: {100 * (p.objective / res.objective - 1):+.1f} %" for p in points
            )
            rows.append((f"{label} stiffness detuned", cells))
    return rows


def _worst_rows(res: DesignResult) -> list[tuple[str, str]]:
    """Where the worst point of the ranges and tolerances lies, when there are any."""
    case = res.worst_case
    if case is None:
        return []
    where = ", ".join(f"{k} = {v:.6g}" for k, v in case.where.items()) or "(no range)"
    state = "converged" if case.converged else "not converged"
    return [
        ("worst case", f"scenario {case.scenario}: {where}"),
        ("worst points", f"{case.points} after {case.rounds} rounds, {state}"),
    ]


def design_table(res: DesignResult, quantity: str) -> str:
    """A text summary of a design result whose objective is the peak of `quantity`."""
    u = text.unit(quantity)
    tuned = res.absorbers if len(res.absorbers) > 1 else [res.absorber]
    rows = [
        row
        for i, ab in enumerate(tuned)
        for row in (
            (f"absorber{f' {i}' if len(tuned) > 1 else ''} mass", f"{ab.mass:.6g} kg"),
            (f"absorber{f' {i}' if len(tuned) > 1 else ''} stiffness", f"{ab.stiffness:.6g} N/m"),
            (f"absorber{f' {i}' if len(tuned) > 1 else ''} damping", f"{ab.damping:.6g} N s/m"),
        )
    ]
    rows += [
        (f"peak {quantity.replace('_', ' ')}", f"{res.objective:.6g} {u}"),
        ("no absorber", f"{res.baselines.no_absorber:.6g} {u}"),
        ("Den Hartog (same mass)", f"{res.baselines.den_hartog:.6g} {u}"),
        *(
            (label, f"{value:.6g} {u}")
            for label, value in (
                ("Warburton H2 (same mass)", res.baselines.warburton_h2),
                ("Nishihara-Asami H-inf", res.baselines.nishihara_asami_hinf),
                ("H-inf, damped subsystem", res.baselines.damped_hinf),
            )
            if value is not None
        ),
        ("reduction vs no absorber", f"{100 * res.reduction:.2f} %"),
        (
            "reduction vs Den Hartog",
            f"{100 * (1 - res.objective / res.baselines.den_hartog):.2f} %",
        ),
        ("worst absorber stroke", f"{res.absorber_stroke:.6g} m"),
        *_detuning_rows(res),
        *_worst_rows(res),
        ("feasible", str(res.feasible)),
        ("method / status", f"{res.method} / {res.status.value}"),
        ("evaluations, wall time", f"{res.evaluations}, {res.wall_time:.2f} s"),
    ]
    width = max(len(k) for k, _ in rows)
    out = "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)
    lines = textwrap.wrap(res.message, 100 - width - 2)
    return out + "".join(
        f"\n{('message' if i == 0 else '').ljust(width)}  {line}" for i, line in enumerate(lines)
    )


def _optimize(args: argparse.Namespace) -> int:
    from optim import optimize
    from service import plots

    problem = _load_problem(
        args.problem,
        method=args.method,
        time_limit=args.time_limit,
        max_evaluations=args.max_evaluations,
        seed=args.seed,
    )
    res = optimize(problem, progress=None if args.quiet else _progress(problem.time_limit))
    if args.json:
        print(json.dumps(res.model_dump(mode="json")))
    else:
        print(design_table(res, problem.quantity))
    if args.plot:
        _save(plots.design(problem, res, _stem(args.problem)), args.plot)
    return 0


def _progress(limit: float) -> Callable[[int, float], bool]:
    """A progress callback printing evaluations, best objective and time to stderr: at the
    first call, then at most twice a second (on one line, redrawn, on a terminal)."""
    start, last = time.monotonic(), -math.inf  # the first call shows at once
    tty = sys.stderr.isatty()

    def show(evaluations: int, best: float) -> bool:
        nonlocal last
        now = time.monotonic()
        if now - last >= 0.5:
            last = now
            line = (
                f"evaluations {evaluations}, best {best:.6g}, "
                f"{now - start:.1f} of at most {limit:g} s"
            )
            print(f"\r{line}\033[K" if tty else line, end="" if tty else "\n", file=sys.stderr)
        return False

    return show


def _main_job(args: argparse.Namespace) -> int:
    from optim import optimize
    from service import load_models, plots
    from solver import simulate

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scn = _load_scenario(str(EXAMPLES / "parametric_10m.json"))
    results = {
        "no absorber": simulate(scn.without_absorbers(), samples=plots.SAMPLES),
        "paper absorber": simulate(scn, samples=plots.SAMPLES),
    }
    print("Paper parametric case (Hamza et al. 2020, Table 4): subsystem at 10 m")
    print(peak_table(results))
    plots.save(plots.histories(results, "Paper parametric case, 10 m"), str(out / "paper_case.png"))
    crane = _load_problem(str(EXAMPLES / "crane_cab.json"))
    study = load_models.cross(crane)  # the crane cab tuned under each load model
    for name in ("parametric_problem", "crane_cab"):
        problem = _load_problem(str(EXAMPLES / f"{name}.json"))
        model = problem.scenarios[0].load_model
        res = study.tuned[load_models.MODELS.index(model)] if name == "crane_cab" else None
        res = res or optimize(problem)
        print(f"\nOptimised absorber: examples/{name}.json ({problem.quantity}, {res.method})")
        print(design_table(res, problem.quantity))
        plots.save(plots.design(problem, res, name), str(out / f"{name}.png"))
        if res.detuning:
            plots.save(plots.detuning(res, name), str(out / f"{name}_detuning.png"))
    print("\nThe crane cab (load 1.2 x the girder) tuned under each load model, each design")
    print(f"evaluated under every model ({crane.quantity}):")
    print(load_models.cross_table(study, crane.quantity))
    title = "Crane cab: tuned under each load model, evaluated under each"
    plots.save(
        load_models.cross_figure(study, crane.quantity, title),
        str(out / "crane_cab_load_models.png"),
    )
    ratio = load_models.threshold(crane.scenarios[0].model_copy(update={"modes": 8}), lo=1e-3)
    gap = f"{100 * load_models.GAP:g} %"
    print(
        f"linear inertia is within {gap} of the full model on this cab only below a load of "
        f"{ratio:.3g} x the girder's mass"
        if ratio is not None
        else f"linear inertia stays within {gap} of the full model on this cab up to 10 x"
    )
    _structures(out)
    print(f"\nplots written to {out}/")
    return 0


def _structures(out: Path) -> None:
    """Beyond one pinned span: the cab on a two-span runway and a clamped portal, optimised,
    with their mode shapes and deflection envelopes plotted."""
    from optim import optimize
    from service import plots

    for name, what in STRUCTURES.items():
        problem = _load_problem(str(EXAMPLES / f"{name}.json"))
        res = optimize(problem)
        print(f"\nOptimised absorber: examples/{name}.json, {what}")
        print(f"({problem.quantity}, {res.method})")
        print(design_table(res, problem.quantity))
        plots.save(plots.design(problem, res, name), str(out / f"{name}.png"))
        plots.save(plots.mode_shapes(problem.scenarios[0]), str(out / f"{name}_modes.png"))
        title = f"{what}: peak deflection along the beam"
        plots.save(
            plots.deflection_envelope(problem, res, title), str(out / f"{name}_envelope.png")
        )


#: The demo's structures beyond one pinned span: example name, what it is.
STRUCTURES = {
    "runway_two_spans": "the crane cab on a runway of two 20 m spans",
    "clamped_portal": "a spindle head on a clamped machine-tool portal",
}


def _batch(args: argparse.Namespace) -> int:
    from service import catalogue, catalogue_report
    from service.jobs.store import JobStore
    from service.settings import Settings

    try:
        entries = catalogue.load_catalogue(Path(args.input))
    except catalogue.CatalogueError as exc:
        raise UsageError(str(exc)) from exc
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    previous = catalogue.read_records(out / "results.jsonl")
    settings = Settings()
    store = JobStore(args.storage or settings.database_url)
    executor = (
        catalogue.dask_executor(args.scheduler)
        if args.scheduler
        else catalogue.local_executor(args.workers or os.cpu_count() or 1)
    )
    try:
        with ExitStack() as stack:
            try:
                ex = stack.enter_context(executor)
            except (OSError, TimeoutError) as exc:  # nothing answers at --scheduler
                raise UsageError(f"--scheduler {args.scheduler}: {exc}") from exc
            with catalogue.progress(len(entries)) as echo:
                records = catalogue.run(
                    entries,
                    ex,
                    store,
                    shards=args.shards,
                    echo=echo,
                    lease=settings.job_lease,
                    force=args.force,
                )
            images = catalogue.draw(entries, records, ex)
    finally:
        store.close()
    catalogue_report.write(out, records, previous, images)
    print(catalogue_report.summary_table(records, previous))
    failed = sum(r.state == "failed" for r in records)
    worse = [r.name for r in records if catalogue.worsened(r, previous.get(r.name))]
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
            f"{100 * catalogue.WORSE:g} %: {', '.join(worse)}",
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

    from service.api.tenants import TokensFileError
    from service.settings import Settings

    if args.workers is not None:
        os.environ["DVATUNE_WORKERS"] = str(args.workers)
    try:
        Settings().tokens()  # a tokens file it cannot use: say so before serving
    except TokensFileError as exc:
        raise UsageError(str(exc)) from exc
    uvicorn.run("service.api.factory:create_app", factory=True, host=args.host, port=args.port)
    return 0


def _token(args: argparse.Namespace) -> int:
    from service.api.tenants import NAME, digest

    if not NAME.fullmatch(args.tenant):
        raise UsageError(f"tenant {args.tenant!r}: letters, digits and `_.-`, at most 64")
    token = secrets.token_urlsafe(32)
    print(f"token (give it to {args.tenant}; it is not stored): {token}")
    print(f"line for the DVATUNE_API_TOKENS file:\n{args.tenant} {digest(token)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``dvatune``."""
    p = argparse.ArgumentParser(prog="dvatune", description=__doc__)
    p.add_argument("--version", action="version", version=f"dvatune {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="simulate a Scenario JSON file")
    s.add_argument("scenario", help="path to a Scenario JSON file (- reads standard input)")
    s.add_argument("--samples", type=int, default=None, help="series samples over the window")
    s.add_argument("--plot", default=None, help="write a PNG of the histories here")
    s.add_argument("--json", action="store_true", help="print the SimulationResult as JSON")
    s.set_defaults(func=_simulate)
    o = sub.add_parser("optimize", help="tune the absorber of a DesignProblem JSON file")
    o.add_argument("problem", help="path to a DesignProblem JSON file (- reads standard input)")
    o.add_argument("--method", choices=list(get_args(Method)), default=None)
    o.add_argument("--time-limit", type=float, default=None, help="wall-time budget, s")
    o.add_argument("--max-evaluations", type=_positive, default=None, help="evaluation budget")
    o.add_argument("--seed", type=int, default=None, help="seed of every random choice")
    o.add_argument("--quiet", action="store_true", help="no progress on standard error")
    o.add_argument("--plot", default=None, help="write a PNG of the histories here")
    o.add_argument("--json", action="store_true", help="print the DesignResult as JSON")
    o.set_defaults(func=_optimize)
    v = sub.add_parser("serve", help="serve the HTTP API with uvicorn")
    v.add_argument("--host", default="127.0.0.1")
    v.add_argument("--port", type=int, default=8000)
    v.add_argument("--workers", type=int, default=None, help="solver processes")
    v.set_defaults(func=_serve)
    t = sub.add_parser("token", help="make a tenant's bearer token and its tokens-file line")
    t.add_argument("tenant", help="the tenant's name")
    t.set_defaults(func=_token)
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
    except BrokenPipeError:  # the reader (`| head`) left: nothing more to say
        sys.stdout = open(os.devnull, "w")  # (closed by the interpreter at exit)
        return 0


if __name__ == "__main__":
    sys.exit(main())
