"""Service benchmark against a real uvicorn on loopback.

Run: ``python bench/service.py``. Starts ``dvatune serve`` on a free port, then:

1. ``POST /v1/simulate`` with the solver bench scenario from 16 concurrent clients, each
   sending its next request as soon as it has an answer: the saturation throughput in
   requests/s (target >= 200), with p50 and p99 latency (mostly queueing: by Little's law
   16 clients at R req/s wait 16/R s on average);
2. the same 16 clients paced to offer 200 requests/s together: p50 and p99 latency measured
   from each request's scheduled send time, so a slow answer also counts the delay it causes
   the next request (target p99 <= 50 ms);
3. ``GET /health`` latency while every job worker runs a job (target p99 <= 100 ms).

Traffic goes to 127.0.0.1 only; every loop is bounded in count and time. The load generator
shares the machine's cores with the service, so it is a minimal keep-alive HTTP/1.1 client on
asyncio streams (one connection per client, the request's bytes built once): about 0.2 ms of
CPU per request, where an httpx.AsyncClient took 2.9 ms, more than the service's own process
(1.4 ms), and its lateness counted as the service's latency.
"""

from __future__ import annotations

import asyncio
import gc
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.scenarios import crane_bench
from tests.service.servers import free_port, start_server

ROOT = Path(__file__).resolve().parent.parent
CLIENTS = 16
REQUESTS = 1600
#: Seconds left to the job workers (spawned processes) to finish importing the solver
#: stack after /health first answers, so that their start-up does not load the measurement.
STARTUP = 8.0
#: Offered load of the paced phase, requests/s.
RATE = 200.0
HEALTH_PROBES = 200


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


class _Connection:
    """One keep-alive HTTP/1.1 connection to the service under test, on asyncio streams."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    @classmethod
    async def open(cls, port: int) -> _Connection:
        return cls(*await asyncio.open_connection("127.0.0.1", port))

    async def send(self, request: bytes) -> None:
        """Send one request and read its whole response; raise unless the status is 200."""
        self.writer.write(request)
        head = await self.reader.readuntil(b"\r\n\r\n")
        length = 0
        for line in head.split(b"\r\n")[1:]:
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        await self.reader.readexactly(length)
        if head[9:12] != b"200":
            raise RuntimeError(f"the service answered {head.splitlines()[0]!r}")

    def close(self) -> None:
        self.writer.close()


def _simulate_request(port: int) -> bytes:
    """The bytes of ``POST /v1/simulate`` with the bench scenario."""
    body = crane_bench().model_dump_json().encode()
    head = (
        f"POST /v1/simulate HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
    )
    return head.encode() + body


async def _connections(port: int) -> list[_Connection]:
    """`CLIENTS` open connections, each warmed by one request (the pool's processes too)."""
    conns = [await _Connection.open(port) for _ in range(CLIENTS)]
    request = _simulate_request(port)
    for c in conns:
        await c.send(request)
    return conns


async def _simulate_load(port: int) -> tuple[float, list[float]]:
    request = _simulate_request(port)
    latencies: list[float] = []
    left = REQUESTS

    async def client(conn: _Connection) -> None:
        nonlocal left
        while left > 0:
            left -= 1
            t = time.perf_counter()
            await conn.send(request)
            latencies.append(time.perf_counter() - t)

    conns = await _connections(port)
    t0 = time.perf_counter()
    await asyncio.gather(*(client(c) for c in conns))
    wall = time.perf_counter() - t0
    for c in conns:
        c.close()
    return REQUESTS / wall, latencies


async def _paced_load(port: int) -> tuple[float, list[float]]:
    request = _simulate_request(port)
    latencies: list[float] = []
    per_client = REQUESTS // CLIENTS
    period = CLIENTS / RATE  # each client's interval between sends, s

    async def client(conn: _Connection, i: int, start: float) -> None:
        for k in range(per_client):
            due = start + (k + i / CLIENTS) * period
            await asyncio.sleep(max(0.0, due - time.perf_counter()))
            await conn.send(request)
            latencies.append(time.perf_counter() - due)

    conns = await _connections(port)
    t0 = time.perf_counter() + 0.1
    await asyncio.gather(*(client(c, i, t0) for i, c in enumerate(conns)))
    wall = time.perf_counter() - t0
    for c in conns:
        c.close()
    return len(latencies) / wall, latencies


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
        # 16 clients: room for them all in the solver pool's queue (8 by default, past which
        # a call is refused with a 503 at once)
        pending = {"DVATUNE_MAX_PENDING": str(CLIENTS)}
        server = start_server(port, Path(tmp) / "bench.db", workers=2, job_workers=2, env=pending)
        try:
            time.sleep(STARTUP)
            gc.collect()
            gc.freeze()  # the load generator's own collections must not count as latency
            rate, lat = asyncio.run(_simulate_load(port))
            print(f"POST /v1/simulate, {CLIENTS} clients, {REQUESTS} requests (bench scenario)")
            print(f"  saturation: requests/s  {rate:8.1f}   (target >= 200)")
            print(f"              p50         {1e3 * statistics.median(lat):8.1f} ms")
            print(f"              p99         {1e3 * _pct(lat, 0.99):8.1f} ms")
            rate, lat = asyncio.run(_paced_load(port))
            print(f"  paced at {RATE:.0f} req/s offered: achieved {rate:6.1f} req/s")
            print(f"              p50         {1e3 * statistics.median(lat):8.1f} ms")
            print(f"              p99         {1e3 * _pct(lat, 0.99):8.1f} ms (target <= 50 ms)")
            health = _health_under_jobs(url)
            print(f"GET /health while every job worker runs ({HEALTH_PROBES} probes)")
            print(f"  p50         {1e3 * statistics.median(health):8.2f} ms")
            print(f"  p99         {1e3 * _pct(health, 0.99):8.2f} ms (target <= 100 ms)")
        finally:
            server.terminate()
            server.wait(timeout=60)


if __name__ == "__main__":
    main()
