"""Supervision against real uvicorn processes: a killed solver process or job worker is
replaced, the pool's children die with their server, a full pool answers 503 at once."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sqlite3
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.exceptions import HTTPException

from service.api.factory import create_app
from service.api.pool import CLIENT_CLOSED, Busy, Overdue, SolverPool
from service.settings import Settings
from solver import SimulationResult
from tests.conftest import ROOT
from tests.service.procs import alive, children
from tests.service.servers import free_port, start_server

#: On the shared PostgreSQL database: under pytest-xdist such tests run on one worker
#: (`--dist loadgroup`), one at a time.
POSTGRESQL = pytest.mark.xdist_group("postgresql")

SCENARIO = json.loads((ROOT / "examples" / "parametric_10m.json").read_text())
PROBLEM = json.loads((ROOT / "examples" / "crane_cab.json").read_text())


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        for child in children(todo.pop()):
            out.append(child)
            todo.append(child)
    return out


def _pool_children(server: int) -> list[int]:
    """The solver processes: children of the server's fork server."""
    forkservers = [p for p in children(server) if "forkserver" in _cmdline(p)]
    return [c for f in forkservers for c in children(f)]


def _job_workers(server: int) -> list[int]:
    return [p for p in children(server) if "spawn_main" in _cmdline(p)]


def _until(condition: object, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, what
        time.sleep(0.2)


def _pause(pid: int, db: Path) -> None:
    """SIGSTOP process `pid` at a moment it holds no lock on the SQLite store `db`.

    A process stopped inside a transaction keeps the database's lock, and every other
    process waits for it (SQLite cannot break another process's lock): that would test a
    stalled database, not the silent worker whose lease lapses. After each stop an exclusive
    transaction, which no other lock allows, says whether the pause landed between two;
    else the process runs on for a moment and is stopped again.
    """
    for _ in range(200):
        os.kill(pid, signal.SIGSTOP)
        con = sqlite3.connect(db, timeout=2.0)
        try:
            con.execute("BEGIN EXCLUSIVE")
            con.rollback()
            return
        except sqlite3.OperationalError:
            pass
        finally:
            con.close()
        os.kill(pid, signal.SIGCONT)
        time.sleep(0.01)
    raise AssertionError(f"process {pid} never paused outside a transaction")


@pytest.fixture
def server(tmp_path: Path) -> Iterator[tuple[str, int]]:
    port = free_port()
    proc = start_server(port, tmp_path / "jobs.db", env={"DVATUNE_JOB_LEASE": "2"})
    try:
        yield f"http://127.0.0.1:{port}", proc.pid
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)


def test_a_killed_solver_process_is_replaced(server: tuple[str, int]) -> None:
    url, pid = server
    assert httpx.post(f"{url}/v1/simulate", json=SCENARIO, timeout=60).status_code == 200
    (child,) = _pool_children(pid)
    os.kill(child, signal.SIGKILL)
    _until(lambda: not alive(child), "the solver process did not die")
    r = httpx.post(f"{url}/v1/simulate", json=SCENARIO, timeout=60)
    assert r.status_code == 200, r.text  # run again once on a fresh pool
    (fresh,) = _pool_children(pid)
    assert fresh != child
    health = httpx.get(f"{url}/health", timeout=10)
    assert health.status_code == 200, health.text
    assert health.json()["checks"]["solver_pool"] == "ok"


def test_a_killed_job_worker_is_restarted_and_its_job_runs(server: tuple[str, int]) -> None:
    url, pid = server
    _until(lambda: len(_job_workers(pid)) == 1, "no job worker started")
    (worker,) = _job_workers(pid)
    os.kill(worker, signal.SIGKILL)
    _until(lambda: not alive(worker), "the job worker did not die")
    body = dict(PROBLEM, method="optuna", max_evaluations=64)
    job = httpx.post(f"{url}/v1/jobs", json=body, timeout=10).json()["id"]

    def done() -> bool:
        state = httpx.get(f"{url}/v1/jobs/{job}", timeout=10).json()["state"]
        return state in ("succeeded", "failed", "cancelled")

    _until(done, "the job never ended", timeout=180)
    assert httpx.get(f"{url}/v1/jobs/{job}", timeout=10).json()["state"] == "succeeded"
    (again,) = _job_workers(pid)
    assert again != worker


def test_solver_processes_die_with_their_server(tmp_path: Path) -> None:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    proc = start_server(port, tmp_path / "jobs.db", workers=2)
    for _ in range(2):
        assert httpx.post(f"{url}/v1/simulate", json=SCENARIO, timeout=60).status_code == 200
    family = _descendants(proc.pid)
    assert _pool_children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _until(lambda: not any(alive(p) for p in family), "a child outlived its server", 30)
    again = start_server(port, tmp_path / "jobs.db")  # nothing holds the port
    again.send_signal(signal.SIGTERM)
    again.wait(timeout=60)


def test_a_full_pool_refuses_at_once_with_retry_after() -> None:
    async def scenario() -> None:
        pool = SolverPool(workers=1, queue=0)
        try:
            slow = asyncio.create_task(pool.run(time.sleep, 1.0))
            await asyncio.sleep(0)  # the first call takes the only place
            assert pool.pending == 1
            with pytest.raises(Busy) as refused:
                await pool.run(time.sleep, 0.0)
            assert refused.value.status_code == 503
            assert refused.value.headers == {"Retry-After": "1"}
            await slow
            assert await pool.run(abs, -2) == 2  # free again
        finally:
            pool.shutdown()

    asyncio.run(scenario())


@contextmanager
def _pool(queue: int = 0) -> Iterator[SolverPool]:
    """One solver process (and `queue` places to wait), shut down after the block."""
    pool = SolverPool(workers=1, queue=queue)
    try:
        yield pool
    finally:
        pool.shutdown()


def _mark_and_sleep(path: str, seconds: float) -> None:
    """Write this process's pid to `path`, then sleep (a call that is surely running)."""
    Path(path).write_text(str(os.getpid()))
    time.sleep(seconds)


def test_abandoned_and_overdue_calls_are_stopped_and_their_process_replaced(
    tmp_path: Path,
) -> None:
    """A running call whose client has gone, or past its deadline, is stopped: its process is
    killed (no abandoned work holds it) and replaced; the pool goes on serving."""

    async def stopped(mark: Path, **how: object) -> int:
        call = asyncio.create_task(pool.run(_mark_and_sleep, str(mark), 600.0, **how))  # type: ignore[arg-type]
        while not mark.exists():  # running
            assert not call.done(), "stopped before it ran: a busy machine needs a longer deadline"
            await asyncio.sleep(0.05)
        if "gone" not in how:
            with pytest.raises(Overdue) as overdue:
                await call
            assert overdue.value.status_code == 504
        else:
            left.set()
            with pytest.raises(HTTPException) as closed:
                await call
            assert closed.value.status_code == CLIENT_CLOSED
        return int(mark.read_text())

    async def scenario() -> None:
        first = await pool.run(os.getpid)
        killed = await stopped(tmp_path / "a", gone=left.wait)
        assert killed == first
        _until(lambda: not alive(killed), "the abandoned call's process lives on")
        second = await pool.run(os.getpid)
        assert second != first
        killed = await stopped(tmp_path / "b", within=5.0)
        assert killed == second
        _until(lambda: not alive(killed), "the overdue call's process lives on")
        assert await pool.run(abs, -2) == 2
        assert pool.stopped == 2 and pool.pending == 0

    left = asyncio.Event()
    with _pool() as pool:
        asyncio.run(scenario())


def _mark_and_poll(path: str) -> None:
    """Write this process's pid to `path`, then wait, polling the pool's stop request as the
    solver and the optimisers do (`solver.integrate.check_stop`)."""
    from solver.integrate import check_stop

    Path(path).write_text(str(os.getpid()))
    while True:
        check_stop()
        time.sleep(0.001)


def test_a_call_that_polls_is_stopped_and_keeps_its_process(tmp_path: Path) -> None:
    """Asked to stop, a call that polls ends by itself: its process is not killed."""

    async def scenario() -> None:
        mark, left = tmp_path / "polling", asyncio.Event()
        call = asyncio.create_task(pool.run(_mark_and_poll, str(mark), gone=left.wait))
        while not mark.exists():
            await asyncio.sleep(0.05)
        left.set()
        with pytest.raises(HTTPException) as closed:
            await call
        assert closed.value.status_code == CLIENT_CLOSED
        assert await pool.run(os.getpid) == int(mark.read_text())  # the same process
        assert pool.stopped == 1

    with _pool() as pool:
        asyncio.run(scenario())


def test_a_waiting_call_whose_client_goes_costs_no_process(tmp_path: Path) -> None:
    """A call still waiting for a process when its client goes is dropped: it never reaches
    a process, so no process is killed for it (pebble would have handed it to one)."""

    async def scenario() -> None:
        mark, done = tmp_path / "running", asyncio.Event()
        running = asyncio.create_task(pool.run(_mark_and_poll, str(mark), gone=done.wait))
        while not mark.exists():  # it holds the only process until `done`
            await asyncio.sleep(0.05)
        left = asyncio.Event()
        waiting = asyncio.create_task(pool.run(os.getpid, gone=left.wait))
        await asyncio.sleep(0.2)
        left.set()
        with pytest.raises(HTTPException) as closed:
            await waiting
        assert closed.value.status_code == CLIENT_CLOSED
        assert not running.done()  # undisturbed
        done.set()  # then it stops by itself, keeping its process
        with pytest.raises(HTTPException):
            await running
        assert await pool.run(os.getpid) == int(mark.read_text())  # the same process
        assert pool.stopped == 2 and pool.pending == 0

    with _pool(queue=1) as pool:
        asyncio.run(scenario())


def test_a_pool_that_gives_up_on_an_idle_death_is_revived() -> None:
    """pebble declares its pool broken when a child dies between calls: readiness says so
    and the server's sweep (`revive`) replaces the pool, with no call needed."""

    async def scenario() -> None:
        child = await pool.run(os.getpid)
        os.kill(child, signal.SIGKILL)
        _until(lambda: not pool.healthy(), "pebble kept a pool whose child died")
        assert pool.revive() and pool.healthy() and pool.replaced == 1
        assert not pool.revive()  # once
        assert await pool.run(os.getpid) not in (child, os.getpid())

    with _pool() as pool:
        asyncio.run(scenario())


def test_the_work_of_a_client_that_gives_up_is_stopped(tmp_path: Path) -> None:
    """Over HTTP: a client that gives up on a 10-minute optimisation frees the only solver
    process, which stops at its next step (and is kept): the next call is served."""
    port = free_port()
    env = {"DVATUNE_MAX_SYNC_TIME_LIMIT": "600"}
    proc = start_server(port, tmp_path / "jobs.db", workers=1, job_workers=0, env=env)
    try:
        url = f"http://127.0.0.1:{port}"
        assert httpx.post(f"{url}/v1/simulate", json=SCENARIO, timeout=60).status_code == 200
        (child,) = _pool_children(proc.pid)
        body = dict(PROBLEM, method="optuna", max_evaluations=10_000_000, time_limit=600.0)
        with pytest.raises(httpx.ReadTimeout):
            httpx.post(f"{url}/v1/optimize", json=body, timeout=1.0)
        r = httpx.post(f"{url}/v1/simulate", json=SCENARIO, timeout=120)  # not 600 s later
        assert r.status_code == 200, r.text
        assert _pool_children(proc.pid) == [child]  # it stopped by itself: not killed
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)


def test_liveness_readiness_and_the_series_cap() -> None:
    settings = Settings(workers=1, job_workers=0, max_series_values=10_000)
    with TestClient(create_app(settings)) as http:
        assert http.get("/livez").json() == {"status": "ok", "checks": None}
        ready = http.get("/health")
        assert ready.status_code == 200
        assert ready.json()["checks"] == {"store": "ok", "solver_pool": "ok", "job_workers": "ok"}
        r = http.post("/v1/simulate?samples=2000", json=SCENARIO)  # 2000 x (2 + 6) values
        assert r.status_code == 422
        assert [e["loc"] for e in r.json()["errors"]] == [["query", "samples"]]
        assert "at most 1250 samples" in r.json()["errors"][0]["msg"]
        assert "POST /v1/simulate/series" in r.json()["errors"][0]["msg"]
        whole = http.post("/v1/simulate?samples=1250", json=SCENARIO)
        assert whole.status_code == 200
        series = whole.json()["series"]
        csv = http.post("/v1/simulate/series?samples=1250", json=SCENARIO)
        assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
        head, *rows = csv.text.splitlines()
        assert head.split(",") == ["time", "midspan_deflection"] + [
            f"subsystems[0].{q}" for q in series["subsystems"][0] if q != "absorbers"
        ]  # (`absorbers`: each one's stroke with several, here none)
        assert series["subsystems"][0]["absorbers"] == []
        table = np.loadtxt(rows, delimiter=",")
        assert table.shape == (1250, 8)
        assert table[:, 0].tolist() == series["time"]  # the same numbers, every digit
        assert table[:, 7].tolist() == series["subsystems"][0]["beam_deflection"]
        long = http.post("/v1/simulate/series?samples=20000", json=SCENARIO)  # past the cap
        assert long.status_code == 200 and len(long.text.splitlines()) == 20001
        assert os.listdir(http.app.state.spool) == []  # each file gone once read


def test_a_long_answer_is_streamed_from_a_file() -> None:
    """An answer past `SPOOLED` bytes (100,000 samples: about 16 MB) is spooled to a file by
    the solver process and streamed from it: the same JSON, and nothing left behind."""
    from service.api.routes.solver import SPOOLED

    with TestClient(create_app(Settings(workers=1, job_workers=0))) as http:
        r = http.post("/v1/simulate?samples=100000", json=SCENARIO)
        assert r.status_code == 200
        assert int(r.headers["content-length"]) == len(r.content) > SPOOLED
        res = SimulationResult.model_validate_json(r.content)
        assert res.series is not None and len(res.series.time) == 100_000
        assert os.listdir(http.app.state.spool) == []


@POSTGRESQL
def test_a_store_that_goes_away_is_a_503_and_comes_back() -> None:
    """PostgreSQL behind a proxy that drops every connection: the jobs routes answer 503 with
    Retry-After, readiness says why, and both recover once it is back."""
    from tests.service.proxy import Proxy

    proxy = Proxy(("127.0.0.1", 5432))
    url = f"postgresql+psycopg://postgres@127.0.0.1:{proxy.port}/test"
    try:
        with TestClient(create_app(Settings(database_url=url, workers=1, job_workers=0))) as http:
            assert http.get("/v1/jobs").status_code == 200
            proxy.drop()
            r = http.get("/v1/jobs")
            assert r.status_code == 503, r.text
            assert r.headers["Retry-After"] == "5"
            assert r.headers["content-type"] == "application/problem+json"
            assert "SELECT" not in r.text and "psycopg" not in r.text
            health = http.get("/health")
            assert health.status_code == 503
            assert health.json()["checks"]["store"].startswith("unreachable")
            proxy.restore()
            assert http.get("/v1/jobs").status_code == 200
            assert http.get("/health").status_code == 200
    finally:
        proxy.close()


@POSTGRESQL
def test_a_store_that_stalls_is_a_503_not_a_hang_and_comes_back() -> None:
    """PostgreSQL behind a proxy that accepts and forwards nothing: no request hangs (503 with
    Retry-After after `store_timeout`), readiness says why, liveness stays 200, and once the
    proxy forwards again every request is answered and nothing stored was lost."""
    from tests.service.proxy import Proxy

    proxy = Proxy(("127.0.0.1", 5432))
    url = f"postgresql+psycopg://postgres@127.0.0.1:{proxy.port}/test"
    settings = Settings(database_url=url, workers=1, job_workers=0, store_timeout=2.0)
    try:
        with TestClient(create_app(settings)) as http:
            job = http.post("/v1/jobs", json=PROBLEM).json()["id"]
            proxy.stall()
            for r in (
                http.get("/v1/jobs"),
                http.get(f"/v1/jobs/{job}"),
                http.post("/v1/jobs", json=PROBLEM),
                http.delete(f"/v1/jobs/{job}"),
            ):
                assert r.status_code == 503, r.text
                assert r.headers["Retry-After"] == "5"
                assert "not answering" in r.json()["detail"]
            health = http.get("/health")
            assert health.status_code == 503
            assert health.json()["checks"]["store"] == "no answer within 2.0 s"
            assert http.get("/livez").status_code == 200
            assert http.post("/v1/simulate", json=SCENARIO).status_code == 200  # no store
            proxy.resume()
            _until(lambda: http.get(f"/v1/jobs/{job}").status_code == 200, "no recovery")
            assert http.get(f"/v1/jobs/{job}").json()["state"] in ("queued", "cancelled")
            assert http.get("/health").status_code == 200
    finally:
        proxy.resume()
        proxy.close()


@pytest.mark.slow
def test_a_worker_paused_past_its_lease_is_fenced(tmp_path: Path) -> None:
    """SIGSTOP of a job worker past its lease: a second server claims the job anew. Paused
    in turn, it loses the job to the first worker, resumed: that one was fenced off its old
    claim (it stopped computing at once, though its search had minutes left) and claims the
    job a third time. Each claim ends only its own attempt."""
    from service.jobs.store import JobState, JobStore

    lease = {"DVATUNE_JOB_LEASE": "2"}
    db = tmp_path / "jobs.db"
    port = free_port()
    a = start_server(port, db, env=lease)
    store = JobStore(f"sqlite:///{db}")
    b = None

    def attempts(n: int) -> Callable[[], bool]:
        return lambda: store.get(job).attempts >= n  # type: ignore[union-attr]

    try:
        url = f"http://127.0.0.1:{port}"
        body = dict(PROBLEM, method="optuna", max_evaluations=100_000, time_limit=600.0)
        job = httpx.post(f"{url}/v1/jobs", json=body, timeout=10).json()["id"]
        _until(attempts(1), "the job never started")
        (first,) = _job_workers(a.pid)
        _pause(first, db)
        b = start_server(free_port(), db, env=lease)  # requeues the silent job, claims it
        _until(attempts(2), "no second claim", timeout=120)
        (second,) = _job_workers(b.pid)
        _pause(second, db)
        os.kill(first, signal.SIGCONT)  # its renewal is refused: it stops, and is free again
        _until(attempts(3), "the first worker kept computing its old claim", timeout=90)
        os.kill(second, signal.SIGCONT)
        assert httpx.delete(f"{url}/v1/jobs/{job}", timeout=10).status_code == 200
        _until(lambda: store.get(job).state is not JobState.running, "no end", timeout=120)  # type: ignore[union-attr]
        final = store.get(job)
        assert final is not None and final.state is JobState.cancelled and final.attempts == 3
    finally:
        store.close()
        for proc in (a, b):
            if proc is not None:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=60)
