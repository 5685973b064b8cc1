"""Reliability against real uvicorn processes: the server killed with SIGKILL while jobs run
finishes every job after a restart; 100 jobs submitted at once all finish."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import time
from pathlib import Path

import httpx
import pytest

from service.jobs.store import JobState, JobStore
from tests.conftest import ROOT
from tests.service.procs import alive, children
from tests.service.servers import free_port, start_server

BODY = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
#: A short job lease, so that a dead server's jobs are taken over within seconds.
LEASE = {"DVATUNE_JOB_LEASE": "2"}


def submit_and_start(url: str, body: dict, count: int) -> list[str]:
    """Submit `count` jobs of `body` (seeds 0, 1, ...); their ids once the first one runs."""
    ids = [
        httpx.post(f"{url}/v1/jobs", json=dict(body, seed=s), timeout=10).json()["id"]
        for s in range(count)
    ]
    deadline = time.monotonic() + 60
    while httpx.get(f"{url}/v1/jobs/{ids[0]}", timeout=5).json()["state"] != "running":
        assert time.monotonic() < deadline, "no job started"
        time.sleep(0.1)
    return ids


@pytest.mark.slow
def test_sigkill_then_restart_finishes_every_job(tmp_path: Path) -> None:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    db = tmp_path / "jobs.db"
    server = start_server(port, db, env=LEASE)
    ids = submit_and_start(url, dict(BODY, method="optuna", max_evaluations=1024), 3)
    workers = children(server.pid)
    os.kill(server.pid, signal.SIGKILL)  # the server only: its workers must notice by themselves
    server.wait()
    deadline = time.monotonic() + 30
    while any(alive(w) for w in workers):
        assert time.monotonic() < deadline, "orphaned workers kept running"
        time.sleep(0.2)

    server = start_server(port, db, env=LEASE)  # requeues the jobs once their leases expire
    try:
        deadline = time.monotonic() + 240
        states: dict[str, str] = {}
        while time.monotonic() < deadline:
            jobs = {j: httpx.get(f"{url}/v1/jobs/{j}", timeout=5).json() for j in ids}
            states = {j: v["state"] for j, v in jobs.items()}
            if all(s in ("succeeded", "failed", "cancelled") for s in states.values()):
                break
            time.sleep(0.3)
        assert all(s == "succeeded" for s in states.values()), states
        assert all(jobs[j]["result"]["objective"] > 0 for j in ids)
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)


def test_hundred_jobs_submitted_at_once_all_finish(tmp_path: Path) -> None:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = start_server(port, tmp_path / "jobs.db", job_workers=2)
    scn = BODY["scenarios"][0]
    small = dict(BODY, method="optuna", max_evaluations=40)
    small["scenarios"] = [dict(scn, modes=4)]

    async def submit_all() -> list[str]:
        async with httpx.AsyncClient(base_url=url, timeout=60) as http:
            answers = await asyncio.gather(
                *(http.post("/v1/jobs", json=dict(small, seed=s)) for s in range(100))
            )
        assert all(a.status_code == 202 for a in answers), {a.status_code for a in answers}
        return [a.json()["id"] for a in answers]

    try:
        ids = asyncio.run(submit_all())
        assert len(set(ids)) == 100
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            page = httpx.get(f"{url}/v1/jobs", params={"limit": 500}, timeout=10).json()
            states = {j["id"]: j["state"] for j in page["jobs"]}
            if all(s in ("succeeded", "failed", "cancelled") for s in states.values()):
                break
            time.sleep(0.5)
        assert set(states) == set(ids)
        assert all(s == "succeeded" for s in states.values()), states
        results = {j["id"]: j["result"] for j in page["jobs"]}
        assert [results[i]["seed"] for i in ids] == list(range(100))  # each job its own result
        assert all(r["objective"] > 0 for r in results.values()), results[ids[0]]
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)


@pytest.mark.slow
def test_two_servers_share_one_store_and_run_each_job_once(tmp_path: Path) -> None:
    db = tmp_path / "jobs.db"
    ports = [free_port(), free_port()]
    first = start_server(ports[0], db, env=LEASE)
    url = f"http://127.0.0.1:{ports[0]}"
    ids = submit_and_start(url, dict(BODY, method="optuna", max_evaluations=600), 4)
    second = start_server(ports[1], db, env=LEASE)  # its start-up must not take the running job
    store = JobStore(f"sqlite:///{db}")
    try:
        deadline = time.monotonic() + 240
        while not all(j.state is JobState.succeeded for j in store.list_jobs(limit=10)[0]):
            assert time.monotonic() < deadline, [j.state for j in store.list_jobs(limit=10)[0]]
            time.sleep(0.3)
        jobs = store.list_jobs(limit=10)[0]
        assert [j.id for j in jobs] == ids
        assert all(j.attempts == 1 for j in jobs), [j.attempts for j in jobs]  # never twice
    finally:
        store.close()
        for server in (first, second):
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=60)
