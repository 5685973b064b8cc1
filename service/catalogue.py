"""Catalogue runs (``dvatune batch``): re-tune a catalogue of design problems on any
`concurrent.futures` executor.

A catalogue is a directory of DesignProblem JSON files (each named by its file's stem) or a
JSONL file of ``{"name": ..., "problem": {...}}`` lines. Every problem becomes a job of the
service's job store (`service.jobs.store`), so ``dvatune batch`` and the HTTP service share one
history:

- a problem whose reuse key (its canonical input hash with dvatune's version and the solver's
  accuracy settings) already has a succeeded job (from any earlier batch or HTTP job) is not
  run again: its stored result is reused; an upgrade or a changed tolerance solves again,
  and so does ``force``;
- any other problem is run under the job keyed ``batch:<key>`` (made on first sight), which
  a failed or killed run left failed or running and the next run takes over: a batch killed
  half-way and run again ends with every problem done exactly once;
- with ``shards > 1``, a problem whose method has a global search (``optuna``, ``auto``) is
  spread over that many tasks on one optuna study in the job store's database
  (`optim.SharedStudy`), and the best of their results is kept.

The executor is local processes (`local_executor`) or a Dask cluster (`dask_executor`); both
are plain `concurrent.futures.Executor` objects, so the run is the same code either way.
"""

from __future__ import annotations

import json
import os
import secrets
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import optuna
from pydantic import BaseModel, ValidationError

from optim import DesignProblem, DesignResult, SharedStudy, optimize
from service.fields import describe
from service.jobs.leases import follow_parent, renewing
from service.jobs.store import Job, JobStore, canonical_hash, reuse_key
from service.jobs.workers import settle

#: Relative worsening of an objective against the previous run that the report flags.
WORSE = 1e-3
#: Seconds to reach a Dask scheduler.
CONNECT = 10.0
#: Methods with a global search that shards can share.
SHARDABLE = ("optuna", "auto")


class CatalogueError(Exception):
    """The catalogue itself cannot be read (not one of its problems)."""


@dataclass(frozen=True)
class Entry:
    """One named problem of a catalogue.

    `body` is the validated problem's JSON (defaults filled in), None when it is invalid;
    `digest` its canonical hash, `key` its `service.jobs.store.reuse_key` (the hash with dvatune's
    version and the solver's accuracy settings); `error` says what is wrong with an invalid
    one.
    """

    name: str
    body: dict[str, Any] | None
    digest: str
    error: str | None = None
    key: str = ""


def _entry(name: str, raw: Any) -> Entry:
    try:
        problem = DesignProblem.model_validate(raw)
    except ValidationError as exc:
        return Entry(name, None, "", f"invalid design problem\n{describe(exc)}")
    body = problem.model_dump(mode="json")
    return Entry(name, body, canonical_hash(body), key=reuse_key(body))


def load_catalogue(path: Path) -> list[Entry]:
    """The named problems of a directory of JSON files or of a JSONL file, in order.

    Raises
    ------
    CatalogueError
        The path cannot be read, a JSONL line is not an object with a string `name`, or two
        problems share a name. An invalid *problem* is not an error here: its entry carries
        the validation message and the batch reports it as failed.
    """
    entries: list[Entry] = []
    try:
        if path.is_dir():
            for f in sorted(path.glob("*.json")):
                try:
                    raw = json.loads(f.read_text())
                except json.JSONDecodeError as exc:
                    entries.append(Entry(f.stem, None, "", f"{f.name}: not JSON ({exc})"))
                    continue
                entries.append(_entry(f.stem, raw))
        else:
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if not line.strip():
                    continue
                try:
                    item = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise CatalogueError(f"{path}:{n}: not JSON ({exc})") from exc
                if not (isinstance(item, dict) and isinstance(item.get("name"), str)):
                    raise CatalogueError(
                        f'{path}:{n}: expected {{"name": str, "problem": {{...}}}}'
                    )
                entries.append(_entry(item["name"], item.get("problem")))
    except OSError as exc:
        raise CatalogueError(f"{path}: {exc.strerror}") from exc
    if not entries:
        raise CatalogueError(f"{path}: no problems (*.json files or JSONL lines)")
    seen: set[str] = set()
    for e in entries:
        if e.name in seen:
            raise CatalogueError(f"{path}: two problems are named {e.name!r}")
        seen.add(e.name)
    return entries


# --- tasks (run on the executor's workers; module-level so they pickle by reference) -----
def solve(body: dict[str, Any], study: SharedStudy | None = None) -> dict[str, Any]:
    """Optimise one problem; its DesignResult as JSON."""
    problem = DesignProblem.model_validate(body)
    return optimize(problem, study=study).model_dump(mode="json")


def figures(body: dict[str, Any], result: dict[str, Any], name: str) -> dict[str, bytes]:
    """The report's PNG images of one solved problem, by figure name."""
    from service import plots

    problem = DesignProblem.model_validate(body)
    res = DesignResult.model_validate(result)
    out = {
        "histories": plots.png(plots.design(problem, res, name)),
        "convergence": plots.png(plots.convergence(res, f"{name}: convergence")),
    }
    if res.detuning:
        out["detuning"] = plots.png(plots.detuning(res, f"{name}: detuning"))
    if res.front:
        out["front"] = plots.png(plots.front(res, f"{name}: Pareto front"))
    return out


def draw(
    entries: list[Entry], records: list[Record], executor: Executor
) -> dict[str, dict[str, bytes]]:
    """The report's images of every solved problem (`figures`), drawn on the executor.

    A figure that cannot be drawn leaves its problem without images, not the run without
    a report.
    """
    bodies = {e.name: e.body for e in entries if e.body is not None}
    drawn = {
        r.name: executor.submit(figures, bodies[r.name], r.result.model_dump(mode="json"), r.name)
        for r in records
        if r.result is not None
    }
    return {name: f.result() for name, f in drawn.items() if f.exception() is None}


# --- records ---------------------------------------------------------------------------
class Record(BaseModel):
    """One line of ``results.jsonl``: what became of one problem of the catalogue."""

    name: str
    state: str  # succeeded | failed
    reused: bool = False  # the result was already in the store (not run again)
    digest: str = ""
    job_id: str | None = None
    quantity: str = ""  # the objective: the peak of this subsystem quantity
    result: DesignResult | None = None
    error: str | None = None
    wall_time: float = 0.0  # s spent on it in this run


def read_records(path: Path) -> dict[str, Record]:
    """The records of a ``results.jsonl`` by name (empty when there is none)."""
    if not path.exists():
        return {}
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            r = Record.model_validate_json(line)
            out[r.name] = r
    return out


def change(now: Record, before: Record | None) -> float | None:
    """Relative change of the objective from the previous run (None when not comparable)."""
    if before is None or before.result is None or now.result is None:
        return None
    if before.result.objective == 0:
        return None
    return now.result.objective / before.result.objective - 1.0


def worsened(now: Record, before: Record | None) -> bool:
    """Whether `now`'s objective got worse than `before`'s by more than `WORSE`."""
    d = change(now, before)
    return d is not None and d > WORSE


# --- executors -------------------------------------------------------------------------
def _init_worker(parent: int) -> None:
    """Worker initializer: one BLAS thread, and exit when the batch process is gone."""
    settle()
    follow_parent(parent)


@contextmanager
def local_executor(workers: int) -> Iterator[Executor]:
    """`workers` fresh processes; they exit with the batch even when it is killed."""
    ex = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
    try:
        yield ex
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


@contextmanager
def dask_executor(address: str) -> Iterator[Executor]:
    """The Dask distributed cluster whose scheduler is at `address` (`OSError` when none
    answers within `CONNECT` seconds)."""
    from distributed import Client

    with Client(address, timeout=CONNECT) as client:
        yield client.get_executor()


# --- the run ---------------------------------------------------------------------------
@dataclass
class _Running:
    entry: Entry
    job: Job
    started: float
    shards: int
    results: list[dict[str, Any]]


Echo = Callable[[int, int, Record], None]


def merge(results: list[dict[str, Any]]) -> dict[str, Any]:
    """One result from the shards of one search: the best design, every evaluation counted."""
    parsed = [DesignResult.model_validate(r) for r in results]
    # as `optim.methods._base.better`: feasible first, then the lower objective, else the
    # lower violation of the (common) stroke limit, which is the lower stroke
    best = min(
        parsed, key=lambda r: (not r.feasible, r.objective if r.feasible else r.absorber_stroke)
    )
    return best.model_copy(
        update={
            "evaluations": sum(r.evaluations for r in parsed),
            "wall_time": max(r.wall_time for r in parsed),
            "message": f"best of {len(parsed)} shards on one study: {best.message}",
        }
    ).model_dump(mode="json")


def run(
    entries: list[Entry],
    executor: Executor,
    store: JobStore,
    *,
    shards: int = 1,
    echo: Echo | None = None,
    lease: float = 30.0,
    force: bool = False,
) -> list[Record]:
    """Run every entry not already solved; one record per entry, in catalogue order.

    Parameters
    ----------
    entries : list of Entry
        The catalogue (`load_catalogue`).
    executor : concurrent.futures.Executor
        Where the problems run.
    store : JobStore
        The job store the results go to (and reused results come from).
    shards : int
        Tasks per shardable problem, on one optuna study in the store's database.
    echo : callable, optional
        Called as ``echo(done, total, record)`` after each problem.
    lease : float
        Job lease, s (the service's ``job_lease``): the run renews the lease of every job
        it has under way, so that a server sharing the store does not run them too.
    force : bool
        Solve every problem again, even one with a reusable result in the store (which
        stays there: the new results are new jobs).
    """
    records: dict[str, Record] = {}
    total = len(entries)

    def finish(rec: Record) -> None:
        records[rec.name] = rec
        if echo is not None:
            echo(len(records), total, rec)

    running: dict[str, _Running] = {}  # by reuse key
    futures: dict[Future[dict[str, Any]], str] = {}
    # the lease of every job under way is renewed, so that no server sharing the store takes
    # them over
    with renewing(store, lease, lambda: [r.job for r in list(running.values())]):
        _run(entries, executor, store, shards, running, futures, finish, force)
    return [records[e.name] for e in entries]


def _run(
    entries: list[Entry],
    executor: Executor,
    store: JobStore,
    shards: int,
    running: dict[str, _Running],
    futures: dict[Future[dict[str, Any]], str],
    finish: Callable[[Record], None],
    force: bool,
) -> None:
    """Submit every unsolved entry to `executor`, then store and `finish` each as it ends."""
    twins: dict[str, list[Entry]] = {}  # same problem under other names
    # a forced run's jobs are its own: keyed by the run, they leave the stored results alone
    suffix = f":forced-{secrets.token_hex(6)}" if force else ""
    for e in entries:
        if e.body is None:
            finish(Record(name=e.name, state="failed", error=e.error))
            continue
        if e.key in running:
            twins.setdefault(e.key, []).append(e)
            continue
        done = None if force else store.finished(e.key)
        if done is not None:
            finish(_succeeded(e, done.id, done.result or {}, reused=True, wall_time=0.0))
            continue
        job = store.take(store.submit(e.body, idempotency_key=f"batch:{e.key}{suffix}").id)
        k = shards if shards > 1 and e.body["method"] in SHARDABLE else 1
        running[e.key] = _Running(e, job, time.perf_counter(), k, [])
        for study in _studies(store.url, job, k):
            futures[executor.submit(solve, e.body, study)] = e.key
    for fut in as_completed(futures):
        r = running.get(futures[fut])
        if r is None:
            continue  # its job failed already on another shard
        exc = fut.exception()
        if exc is not None:
            del running[r.entry.key]
            error = f"{type(exc).__name__}: {exc}"
            store.fail(r.job.id, error, attempt=r.job.attempts)
            for e in [r.entry, *twins.get(r.entry.key, [])]:
                finish(
                    Record(
                        name=e.name,
                        state="failed",
                        digest=e.digest,
                        job_id=r.job.id,
                        error=error,
                        wall_time=time.perf_counter() - r.started,
                    )
                )
            continue
        r.results.append(fut.result())
        if len(r.results) < r.shards:
            continue
        del running[r.entry.key]
        result = r.results[0] if r.shards == 1 else merge(r.results)
        store.succeed(r.job.id, result, attempt=r.job.attempts)
        for e in [r.entry, *twins.get(r.entry.key, [])]:
            finish(_succeeded(e, r.job.id, result, False, time.perf_counter() - r.started))


def _succeeded(
    e: Entry, job_id: str, result: dict[str, Any], reused: bool, wall_time: float
) -> Record:
    return Record(
        name=e.name,
        state="succeeded",
        reused=reused,
        digest=e.digest,
        quantity=(e.body or {}).get("objective", ""),
        job_id=job_id,
        result=DesignResult.model_validate(result),
        wall_time=wall_time,
    )


def _studies(url: str, job: Job, shards: int) -> list[SharedStudy | None]:
    """The shared study of each shard (None for an unsharded problem)."""
    if shards == 1:
        return [None]
    name = f"dvatune-{job.id}-{job.attempts}"  # a fresh study for each attempt
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    optuna.create_study(storage=url, study_name=name, direction="minimize", load_if_exists=True)
    return [SharedStudy(url, name, k, shards) for k in range(shards)]


def log_line(done: int, total: int, rec: Record, elapsed: float) -> str:
    """A plain progress line (for logs, when stderr is not a terminal)."""
    eta = elapsed / done * (total - done) if done else 0.0
    what = rec.state + (" (reused)" if rec.reused else "")
    if rec.result is not None:
        what += f", objective {rec.result.objective:.6g}, reduction {rec.result.reduction:.1%}"
    return f"[{done}/{total}] {rec.name}: {what}; elapsed {elapsed:.0f} s, ETA {eta:.0f} s"


@contextmanager
def progress(total: int, stream: Any = None) -> Iterator[Echo]:
    """An `Echo`: a tqdm bar on a terminal, plain log lines otherwise."""
    stream = sys.stderr if stream is None else stream
    start = time.perf_counter()
    if stream.isatty():
        from tqdm import tqdm

        with tqdm(total=total, file=stream, unit="problem") as bar:

            def tick(done: int, total: int, rec: Record) -> None:
                bar.set_postfix_str(f"{rec.name}: {rec.state}")
                bar.update(done - bar.n)

            yield tick
    else:

        def line(done: int, total: int, rec: Record) -> None:
            print(log_line(done, total, rec, time.perf_counter() - start), file=stream, flush=True)

        yield line
