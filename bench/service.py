"""Service benchmark against a real uvicorn on loopback.

Run: ``python bench/service.py``. Starts ``dvatune serve`` on a free port, then:

1. ``POST /v1/simulate`` with the solver bench scenario from 16 concurrent clients for a fixed
   number of requests: requests/s, p50 and p99 latency (targets: >= 200 req/s, p99 <= 50 ms);
2. ``GET /health`` latency while every job worker runs a job (target p99 <= 100 ms).

Traffic goes to 127.0.0.1 only; every loop is bounded in count and time.
"""

from __future__ import annotations

import asyncio
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.scenarios import crane_bench
from service.local import free_port, start_server

ROOT = Path(__file__).resolve().parent.parent
CLIENTS = 16
REQUESTS = 800
HEALTH_PROBES = 200


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


async def _simulate_load(url: str) -> tuple[float, list[float]]:
    body = crane_bench().model_dump(mode="json")
    latencies: list[float] = []
    left = REQUESTS

    async def client(http: httpx.AsyncClient) -> None:
        nonlocal left
        while left > 0:
            left -= 1
            t = time.perf_counter()
            r = await http.post(f"{url}/v1/simulate", json=body)
            r.raise_for_status()
            latencies.append(time.perf_counter() - t)

    async with httpx.AsyncClient(timeout=60, limits=httpx.Limits(max_connections=CLIENTS)) as h:
        await h.post(f"{url}/v1/simulate", json=body)  # warm the pool's processes
        t0 = time.perf_counter()
        await asyncio.gather(*(client(h) for _ in range(CLIENTS)))
        wall = time.perf_counter() - t0
    return REQUESTS / wall, latencies


def _health_under_jobs(url: str) -> list[float]:
    problem = (ROOT / "examples" / "crane_cab.json").read_text()
    for seed in range(4):  # more jobs than workers: every worker is busy
        body = httpx.Client().post(
            f"{url}/v1/jobs",
            content=problem.replace('"seed": 0', f'"seed": {seed}'),
            headers={"content-type": "application/json"},
            timeout=10,
        )
        body.raise_for_status()
    time.sleep(2.0)
    out = []
    with httpx.Client(timeout=10) as h:
        for _ in range(HEALTH_PROBES):
            t = time.perf_counter()
            h.get(f"{url}/health").raise_for_status()
            out.append(time.perf_counter() - t)
            time.sleep(0.01)
    return out


def main() -> None:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        server = start_server(port, Path(tmp) / "bench.db", workers=2, job_workers=2)
        try:
            rate, lat = asyncio.run(_simulate_load(url))
            print(f"POST /v1/simulate, {CLIENTS} clients, {REQUESTS} requests (bench scenario)")
            print(f"  requests/s  {rate:8.1f}   (target >= 200)")
            print(f"  p50         {1e3 * statistics.median(lat):8.1f} ms")
            print(f"  p99         {1e3 * _pct(lat, 0.99):8.1f} ms (target <= 50 ms)")
            health = _health_under_jobs(url)
            print(f"GET /health while every job worker runs ({HEALTH_PROBES} probes)")
            print(f"  p50         {1e3 * statistics.median(health):8.2f} ms")
            print(f"  p99         {1e3 * _pct(health, 0.99):8.2f} ms (target <= 100 ms)")
        finally:
            server.terminate()
            server.wait(timeout=60)


if __name__ == "__main__":
    main()
