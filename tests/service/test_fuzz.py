"""Property-based fuzz of every endpoint of the committed ``openapi.yaml`` (schemathesis),
against a real uvicorn: never a 5xx, and every response is one the document declares, with
its declared content type and schema (problem+json included)."""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis import checks

from tests.conftest import ROOT
from tests.service.servers import free_port, start_server

schema = schemathesis.openapi.from_path(ROOT / "openapi.yaml")

#: What every generated request must satisfy.
CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_headers_conformance,
    checks.response_schema_conformance,
]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A real ``dvatune serve``; its jobs queue but never run, its sync optimise is short, its
    streamed series small."""
    port = free_port()
    db = tmp_path_factory.mktemp("fuzz") / "jobs.db"
    proc: subprocess.Popen[bytes] = start_server(
        port,
        Path(db),
        workers=1,
        job_workers=0,
        env={"DVATUNE_MAX_SYNC_TIME_LIMIT": "0.5", "DVATUNE_MAX_STREAMED_VALUES": "100000"},
    )
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)


@schema.parametrize()
@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
def test_every_endpoint_conforms(case: schemathesis.Case, server: str) -> None:
    case.call_and_validate(base_url=server, checks=CHECKS, timeout=60)
