"""Jobs over HTTP: worker processes, the SQLite store, idempotency, cancel, listing."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from optim import DesignResult
from optim.errors import OptimError
from service.api.factory import create_app
from service.settings import Settings
from tests.conftest import ROOT

BODY = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
QUICK = dict(BODY, method="optuna", max_evaluations=64, time_limit=20.0)


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    db = tmp_path_factory.mktemp("jobs") / "jobs.db"
    cfg = Settings(workers=1, job_workers=1, database_url=f"sqlite:///{db}")
    with TestClient(create_app(cfg)) as c:
        yield c


def _wait(client: TestClient, job_id: str, timeout: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["state"] in ("succeeded", "failed", "cancelled"):
            return job  # type: ignore[no-any-return]
        time.sleep(0.2)
    pytest.fail(f"job {job_id} did not finish")


def test_submit_runs_to_a_result(client: TestClient) -> None:
    r = client.post("/v1/jobs", json=QUICK)
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["state"] in ("queued", "running")
    done = _wait(client, job["id"])
    assert done["state"] == "succeeded", done
    res = DesignResult.model_validate(done["result"])
    assert res.objective < res.baselines.no_absorber
    assert done["progress"]["evaluations"] >= 1


def test_idempotency_key(client: TestClient) -> None:
    a = client.post("/v1/jobs", json=QUICK, headers={"idempotency-key": "k-1"})
    b = client.post("/v1/jobs", json=QUICK, headers={"idempotency-key": "k-1"})
    assert a.json()["id"] == b.json()["id"]
    other = dict(QUICK, seed=9)
    c = client.post("/v1/jobs", json=other, headers={"idempotency-key": "k-1"})
    assert c.status_code == 409 and c.headers["content-type"].startswith("application/problem")
    _wait(client, a.json()["id"])


def test_cancel_keeps_the_best_design_found(client: TestClient) -> None:
    """A running job cancelled keeps its best design (budget_exhausted, "cancelled"); a
    queued one ends without a result. The first job runs until cancelled (a budget of
    10^6 evaluations over 600 s), so the second is still queued behind the only worker."""
    long = dict(BODY, method="optuna", max_evaluations=1_000_000, time_limit=600.0)
    jobs = [client.post("/v1/jobs", json=dict(long, seed=s)).json()["id"] for s in range(2)]
    deadline = time.monotonic() + 120
    while True:  # until the first has reported a best design
        first = client.get(f"/v1/jobs/{jobs[0]}").json()
        if first["state"] == "running" and first["progress"]["best"] is not None:
            break
        assert time.monotonic() < deadline, first
        time.sleep(0.1)
    for j in jobs:
        assert client.delete(f"/v1/jobs/{j}").status_code == 200
    ran, queued = (_wait(client, j) for j in jobs)
    assert ran["state"] == "cancelled" and ran["result"] is not None
    res = DesignResult.model_validate(ran["result"])
    assert res.status.value == "budget_exhausted" and res.message.startswith("cancelled")
    assert res.objective <= first["progress"]["best"] < res.baselines.no_absorber
    assert queued["state"] == "cancelled" and queued["result"] is None


def test_unknown_job_and_invalid_body(client: TestClient) -> None:
    r = client.get("/v1/jobs/not-a-job")
    assert r.status_code == 404 and r.json()["status"] == 404
    assert client.delete("/v1/jobs/not-a-job").status_code == 404
    bad = dict(QUICK, bounds={"mass": [3, 1], "stiffness": [1, 2], "damping": [0, 1]})
    r = client.post("/v1/jobs", json=bad)
    assert r.status_code == 422
    assert ["body", "bounds", "mass"] in [e["loc"] for e in r.json()["errors"]]


def test_listing_is_paginated(client: TestClient) -> None:
    """Four jobs of its own, cancelled at once (the test does not lean on the others'
    jobs: under pytest-xdist a module's tests run on either worker)."""
    ids = [client.post("/v1/jobs", json=dict(QUICK, seed=100 + s)).json()["id"] for s in range(4)]
    for j in ids:
        assert client.delete(f"/v1/jobs/{j}").status_code == 200
    for j in ids:
        assert _wait(client, j)["state"] == "cancelled"
    seen, cursor = [], None
    while True:
        params: dict[str, Any] = {"limit": 2} | ({"cursor": cursor} if cursor else {})
        page = client.get("/v1/jobs", params=params).json()
        seen += [j["id"] for j in page["jobs"]]
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert len(seen) == len(set(seen)) and set(ids) <= set(seen)
    cancelled = client.get("/v1/jobs", params={"state": "cancelled"}).json()["jobs"]
    assert cancelled and all(j["state"] == "cancelled" for j in cancelled)
    assert client.get("/v1/jobs", params={"cursor": "zz"}).status_code == 422
    assert client.get("/v1/jobs", params={"state": "done"}).status_code == 422


@pytest.mark.parametrize(
    ("raised", "error"),
    [
        (RuntimeError("SELECT secret FROM internals"), "internal error while optimising"),
        (OptimError("`bounds`: no design fits"), "`bounds`: no design fits"),
    ],
)
def test_a_failed_job_shows_its_refusal_never_internals(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch, raised: Exception, error: str
) -> None:
    from service.jobs import workers
    from service.jobs.store import JobState, JobStore

    def failing(problem: Any, progress: Any = None) -> Any:
        raise raised

    monkeypatch.setattr(workers, "optimize", failing)
    store = JobStore(f"sqlite:///{tmp_path / 'jobs.db'}")
    job = store.submit(dict(BODY, method="optuna"))
    assert workers.run_one(store)
    done = store.get(job.id)
    assert done is not None and done.state is JobState.failed
    assert done.error is not None and done.error.startswith(error) and "SELECT" not in done.error
    store.close()


def test_a_store_error_leaves_the_job_to_its_lease(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The store, not the job, failed: the job stays running (its lease expires and it runs
    again) and the worker's loop backs off instead of dying."""
    import sqlalchemy as sa

    from service.jobs import workers
    from service.jobs.store import JobState, JobStore

    def away(problem: Any, progress: Any = None) -> Any:
        raise sa.exc.OperationalError("UPDATE jobs", {}, Exception("server closed"))

    monkeypatch.setattr(workers, "optimize", away)
    store = JobStore(f"sqlite:///{tmp_path / 'jobs.db'}")
    job = store.submit(dict(BODY, method="optuna"))
    with pytest.raises(sa.exc.OperationalError):
        workers.run_one(store)
    still = store.get(job.id)
    assert still is not None and still.state is JobState.running and still.error is None
    assert store.recover(0.0) == 1  # its lease taken as expired: queued again
    store.close()


def test_a_final_write_is_retried_while_the_store_blinks(monkeypatch: pytest.MonkeyPatch) -> None:
    """`retrying`: a store away for two tries still gets the result; one away for good raises
    (the job's lease then expires and it runs again)."""
    import sqlalchemy as sa

    from service.jobs import workers

    monkeypatch.setattr(workers, "WRITE_BACKOFF", 0.001)
    calls = []

    def blinking() -> None:
        calls.append(1)
        if len(calls) <= 2:
            raise sa.exc.OperationalError("UPDATE", {}, ConnectionError("server closed"))

    workers.retrying(blinking)
    assert len(calls) == 3

    def gone() -> None:
        calls.append(1)
        raise sa.exc.OperationalError("UPDATE", {}, ConnectionError("server closed"))

    calls.clear()
    with pytest.raises(sa.exc.OperationalError):
        workers.retrying(gone)
    assert len(calls) == workers.WRITE_TRIES
