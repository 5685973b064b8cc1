"""Start a local ``dvatune serve`` process: for end-to-end tests and benchmarks."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on (once this returns)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(
    port: int,
    database: Path,
    *,
    workers: int = 1,
    job_workers: int = 1,
    env: dict[str, str] | None = None,
    timeout: float = 60.0,
) -> subprocess.Popen[bytes]:
    """``dvatune serve`` on 127.0.0.1:`port` with its job store in `database`, once healthy.

    `env` adds settings (``DVATUNE_*`` variables). Raises RuntimeError when `/health` does
    not answer within `timeout` seconds.
    """
    env = {
        **os.environ,
        "DVATUNE_DATABASE_URL": f"sqlite:///{database}",
        "DVATUNE_JOB_WORKERS": str(job_workers),
        **(env or {}),
    }
    cmd = [sys.executable, "-m", "service.cli", "serve", "--port", str(port)]
    proc = subprocess.Popen(
        [*cmd, "--workers", str(workers)],
        cwd=Path(__file__).resolve().parents[2],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return proc
        except httpx.TransportError:
            time.sleep(0.2)
    proc.kill()
    proc.wait()
    raise RuntimeError(f"dvatune serve did not answer on port {port} within {timeout} s")
