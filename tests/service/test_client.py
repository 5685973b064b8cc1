"""The Python client: in process (the app's client injected) and against a real uvicorn."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from optim import DesignProblem
from service.api.factory import create_app
from service.client import (
    Client,
    InvalidRequestError,
    JobCancelledError,
    TransportError,
    UnauthorizedError,
)
from service.settings import Settings
from solver import Scenario, simulate
from tests.conftest import ROOT
from tests.service.servers import free_port, start_server

SCENARIO = Scenario.model_validate_json((ROOT / "examples" / "parametric_5m.json").read_text())


@pytest.fixture
def in_process() -> Iterator[Client]:
    with TestClient(create_app(Settings(workers=1, job_workers=0, api_token="t"))) as http:
        yield Client("http://testserver", token="t", http_client=http)


def test_simulate_returns_the_model(in_process: Client) -> None:
    res = in_process.simulate(SCENARIO, samples=5)
    assert res.subsystems == simulate(SCENARIO, samples=5).subsystems


def test_the_client_sends_the_default_load_model(in_process: Client) -> None:
    """A scenario built without load_model is the full moving-mass model over HTTP too."""
    body = json.loads((ROOT / "examples" / "parametric_5m.json").read_text())
    del body["load_model"]
    scn = Scenario.model_validate(body)
    res = in_process.simulate(scn)
    assert res.solver.method == "collocation"
    assert res.subsystems == simulate(scn).subsystems


def test_invalid_request_carries_the_problem(in_process: Client) -> None:
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    with pytest.raises(InvalidRequestError) as info:
        in_process.optimize(DesignProblem.model_validate(body))  # time_limit 60 s > 10 s
    assert ["body", "time_limit"] in [e["loc"] for e in info.value.errors]
    assert info.value.status == 422 and info.value.request.url.path == "/v1/optimize"


def test_wrong_token() -> None:
    with TestClient(create_app(Settings(workers=1, job_workers=0, api_token="t"))) as http:
        with pytest.raises(UnauthorizedError):
            Client("http://testserver", token="wrong", http_client=http).simulate(SCENARIO)


def test_unreachable_service_raises_after_retries() -> None:
    client = Client(f"http://127.0.0.1:{free_port()}", timeout=1.0, retries=1)
    with pytest.raises(TransportError):
        client.simulate(SCENARIO)


@pytest.fixture
def server(tmp_path: Path) -> Iterator[str]:
    port = free_port()
    proc = start_server(port, tmp_path / "s.db")
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_against_real_uvicorn(server: str, tmp_path: Path) -> None:
    with Client(server) as client:
        assert client.health()
        res = client.simulate(SCENARIO)
        assert res.subsystems == simulate(SCENARIO).subsystems
        path = client.series(SCENARIO, 3000, tmp_path / "series.csv")  # streamed to a file
        table = np.loadtxt(path, delimiter=",", skiprows=1)
        expected = simulate(SCENARIO, samples=3000).series
        assert expected is not None and table.shape == (3000, 8)
        assert table[:, 1].tolist() == expected.midspan_deflection
        with pytest.raises(InvalidRequestError, match="samples"):
            client.series(SCENARIO, 1, tmp_path / "no.csv")
        assert not (tmp_path / "no.csv").exists()


@pytest.fixture
def jobs_client(tmp_path: Path) -> Iterator[Client]:
    """The client against an app in process with one job worker and its own store."""
    cfg = Settings(workers=1, job_workers=1, database_url=f"sqlite:///{tmp_path / 'c.db'}")
    with TestClient(create_app(cfg)) as http:
        yield Client("http://testserver", http_client=http)


def _cab(**update: object) -> DesignProblem:
    """The crane cab problem with `update` at the top level."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    return DesignProblem.model_validate(dict(body, **update))


def test_jobs_through_the_client(jobs_client: Client) -> None:
    client = jobs_client
    problem = _cab(method="optuna", max_evaluations=64, time_limit=20.0)
    job = client.submit(problem, idempotency_key="once")
    assert client.submit(problem, idempotency_key="once").id == job.id
    done = client.wait(job.id, timeout=120)
    assert done.state.value == "succeeded" and done.result is not None
    assert done.result.objective < done.result.baselines.no_absorber
    assert [j.id for j in client.jobs().jobs] == [job.id]
    assert client.cancel(job.id).state.value == "succeeded"  # finished jobs stay as they are


def test_wait_raises_for_a_cancelled_job_with_its_partial_result(jobs_client: Client) -> None:
    client = jobs_client
    job = client.submit(_cab(method="optuna", max_evaluations=1_000_000, time_limit=600.0))
    deadline = time.monotonic() + 120
    while client.job(job.id).progress.best is None:  # running, with a best design
        assert time.monotonic() < deadline
        time.sleep(0.1)
    client.cancel(job.id)
    with pytest.raises(JobCancelledError) as info:
        client.wait(job.id, timeout=120)
    assert info.value.job.result is not None
    assert info.value.job.result.message.startswith("cancelled")


def test_token_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    with TestClient(create_app(Settings(workers=1, job_workers=0, api_token="env-t"))) as http:
        monkeypatch.setenv("DVATUNE_API_TOKEN", "env-t")
        assert Client("http://testserver", http_client=http).simulate(SCENARIO).subsystems
        with pytest.raises(UnauthorizedError):
            Client("http://testserver", token="", http_client=http).simulate(SCENARIO)


def test_the_client_imports_only_the_schemas() -> None:
    """`import service.client` loads no solver kernel, optimiser or web app."""
    from tests.service.procs import heavy_modules_after

    assert heavy_modules_after("import service.client") == []
