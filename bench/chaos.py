"""Chaos benchmark: a real server attacked the way a bad night would attack it.

Run: ``python bench/chaos.py``. It starts ``dvatune serve`` (2 solver processes, 2 job
workers, a 2 s lease) on a PostgreSQL store reached through a TCP proxy, in a database of
its own (``dvatune_chaos``), and prints:

1. **Faults under a stream of jobs.** Jobs are submitted throughout (each an optuna search of
   the crane cab, its own seed and idempotency key). In turn: SIGKILL of a solver process, of
   a job worker, of the server (started again on the same port); SIGSTOP of a job worker past
   its lease, then SIGCONT; the database cut away for 5 s; the database stalled (connections
   held open, nothing forwarded) for 5 s. For each fault, the time until the service does
   that work again (and, stalled, how long a request waits for its 503). At the end: jobs
   submitted, completed, lost (target 0), stored
   twice (0), and run twice at once (0: a worker resumed after its job was claimed again must
   stop computing, which its CPU time shows).
2. **Abandoned slow calls.** The p99 of a fast ``POST /v1/simulate`` on an idle server, then
   right after rounds of 10 clients that each give up after 1 s on a slow ``POST
   /v1/optimize`` (target: within 2 x the idle p99).
3. **Slow readers.** 8 clients ask for the largest series the cap allows and read it at
   256 KiB/s: the peak resident memory of the server and all its processes (target < 1 GB).

Traffic goes to 127.0.0.1 only, every wait is bounded.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import psutil
import sqlalchemy as sa

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.service.proxy import Proxy
from tests.service.servers import free_port, start_server

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = json.loads((ROOT / "examples" / "parametric_10m.json").read_text())
PROBLEM = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
DATABASE = "dvatune_chaos"
ADMIN = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
LEASE = 2.0
JOBS_BETWEEN_FAULTS = 6
ROUNDS, ABANDONING, FAST_PER_ROUND, IDLE_SAMPLES = 5, 10, 20, 100
READERS, READ_RATE = 8, 256 * 1024


def _fresh_database() -> None:
    """An empty `DATABASE` (made once; its jobs table emptied)."""
    engine = sa.create_engine(ADMIN, isolation_level="AUTOCOMMIT")
    with engine.connect() as c:
        if not c.execute(
            sa.text("SELECT 1 FROM pg_database WHERE datname = :d"), {"d": DATABASE}
        ).first():
            c.execute(sa.text(f"CREATE DATABASE {DATABASE}"))
    engine.dispose()
    engine = sa.create_engine(ADMIN.rsplit("/", 1)[0] + f"/{DATABASE}")
    with engine.begin() as c:
        c.execute(sa.text("DROP TABLE IF EXISTS dvatune_jobs"))
    engine.dispose()


def _until(condition: Callable[[], object], timeout: float = 120.0) -> float:
    """Seconds until `condition()` is true (polled every 50 ms); raises after `timeout`."""
    start = time.monotonic()
    while True:
        try:
            if condition():
                return time.monotonic() - start
        except httpx.HTTPError:
            pass
        if time.monotonic() - start > timeout:
            raise TimeoutError(f"the service did not recover: {condition.__doc__ or condition}")
        time.sleep(0.05)


def _cmdline(pid: int) -> str:
    try:
        return " ".join(psutil.Process(pid).cmdline())
    except psutil.Error:
        return ""


def _pool_children(server: int) -> list[int]:
    procs = psutil.Process(server).children()
    forkservers = [p for p in procs if "forkserver" in _cmdline(p.pid)]
    return [c.pid for f in forkservers for c in f.children()]


def _job_workers(server: int) -> list[int]:
    return [p.pid for p in psutil.Process(server).children() if "spawn_main" in _cmdline(p.pid)]


class Service:
    """The server under attack, its store behind `proxy`."""

    def __init__(self, tmp: Path) -> None:
        _fresh_database()
        self.proxy = Proxy(("127.0.0.1", 5432))
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            "DVATUNE_DATABASE_URL": f"postgresql+psycopg://postgres@127.0.0.1:{self.proxy.port}/{DATABASE}",
            "DVATUNE_JOB_LEASE": str(LEASE),
            "DVATUNE_MAX_QUEUED_JOBS": "1000",
        }
        self.tmp = tmp
        self.proc = self.start()

    def start(self):  # type: ignore[no-untyped-def]
        return start_server(
            self.port, self.tmp / "unused.db", workers=2, job_workers=2, env=self.env
        )

    def healthy(self) -> bool:
        return httpx.get(f"{self.url}/health", timeout=2).status_code == 200

    def simulate_ok(self) -> bool:
        return httpx.post(f"{self.url}/v1/simulate", json=SCENARIO, timeout=30).status_code == 200

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=60)
        self.proxy.close()


class Jobs:
    """Jobs submitted to the service, each with its own key; what became of them."""

    def __init__(self, service: Service) -> None:
        self.service = service
        self.ids: dict[str, str] = {}  # idempotency key -> job id

    def submit(self, n: int) -> None:
        for _ in range(n):
            key = f"chaos-{len(self.ids)}"
            body = dict(PROBLEM, method="optuna", max_evaluations=600, seed=len(self.ids))
            for _attempt in range(100):  # the store may be away: retry as a client would
                try:
                    r = httpx.post(
                        f"{self.service.url}/v1/jobs",
                        json=body,
                        headers={"idempotency-key": key},
                        timeout=20,
                    )
                    if r.status_code == 202:
                        self.ids[key] = r.json()["id"]
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.5)

    def states(self) -> dict[str, str]:
        out = {}
        for key, job in self.ids.items():
            r = httpx.get(f"{self.service.url}/v1/jobs/{job}", timeout=20)
            out[key] = r.json()["state"] if r.status_code == 200 else "missing"
        return out

    def one_running(self) -> str:
        """The id of a job that is running (waits for one)."""
        found: list[str] = []

        def running() -> bool:
            page = httpx.get(f"{self.service.url}/v1/jobs?state=running", timeout=10).json()["jobs"]
            found[:] = [j["id"] for j in page]
            return bool(found)

        _until(running)
        return found[0]

    def running(self) -> dict[str, int]:
        """The running jobs and their attempts."""
        page = httpx.get(f"{self.service.url}/v1/jobs?state=running", timeout=10).json()["jobs"]
        return {j["id"]: self.attempts(j["id"]) for j in page}

    def attempts(self, job: str) -> int:
        engine = sa.create_engine(ADMIN.rsplit("/", 1)[0] + f"/{DATABASE}")
        with engine.connect() as c:
            n = c.execute(
                sa.text("SELECT attempts FROM dvatune_jobs WHERE id = :i"), {"i": job}
            ).scalar_one()
        engine.dispose()
        return int(n)

    def ended(self, job: str) -> bool:
        state = httpx.get(f"{self.service.url}/v1/jobs/{job}", timeout=10).json()["state"]
        return state in ("succeeded", "failed", "cancelled")


def faults(service: Service, jobs: Jobs) -> tuple[dict[str, float], int]:
    """Each fault in turn, jobs flowing; seconds to recover from each, and how many fenced
    workers went on computing (run twice at once)."""
    recovered: dict[str, float] = {}
    twice = 0
    jobs.submit(JOBS_BETWEEN_FAULTS)

    service.simulate_ok()
    child = _pool_children(service.proc.pid)[0]
    os.kill(child, signal.SIGKILL)
    t = time.monotonic()
    service.simulate_ok()  # the call that meets the dead process runs again once
    recovered["SIGKILL solver process: next simulate answered"] = time.monotonic() - t

    jobs.submit(JOBS_BETWEEN_FAULTS)
    job = jobs.one_running()
    before = jobs.attempts(job)
    worker = _job_workers(service.proc.pid)[0]
    os.kill(worker, signal.SIGKILL)
    t = time.monotonic()

    def replaced() -> bool:
        """the job worker replaced, /health 200"""
        workers = _job_workers(service.proc.pid)
        return len(workers) == 2 and worker not in workers and service.healthy()

    _until(replaced)
    recovered["SIGKILL job worker: replaced, /health 200"] = time.monotonic() - t
    _until(lambda: jobs.ended(job) or jobs.attempts(job) > before)
    recovered["SIGKILL job worker: its job claimed again or ended"] = time.monotonic() - t

    jobs.submit(JOBS_BETWEEN_FAULTS)
    jobs.one_running()
    os.kill(service.proc.pid, signal.SIGKILL)
    t = time.monotonic()
    service.proc.wait()
    service.proc = service.start()  # the port is free: no child of the dead server holds it
    recovered["SIGKILL server: restarted on its port, /health 200"] = time.monotonic() - t

    jobs.submit(JOBS_BETWEEN_FAULTS)
    jobs.one_running()
    paused = next(
        w for w in _job_workers(service.proc.pid) if psutil.Process(w).cpu_percent(0.5) > 20
    )
    running = jobs.running()
    os.kill(paused, signal.SIGSTOP)
    t = time.monotonic()

    def claimed_again() -> bool:
        """a running job of the paused worker claimed again"""
        return any(jobs.attempts(job) > n for job, n in running.items())

    _until(claimed_again)
    recovered["SIGSTOP job worker past its lease: its job claimed again"] = time.monotonic() - t

    def drained() -> bool:
        """no job queued: a resumed worker has no new job to take"""
        page = httpx.get(f"{service.url}/v1/jobs?state=queued&limit=1", timeout=10).json()
        return not page["jobs"]

    _until(drained, 600)
    os.kill(paused, signal.SIGCONT)
    time.sleep(LEASE)  # its next renewal is refused within a third of the lease: it stops
    cpu = psutil.Process(paused).cpu_times()
    time.sleep(3.0)
    again = psutil.Process(paused).cpu_times()
    busy = (again.user + again.system) - (cpu.user + cpu.system)
    if busy > 1.5:  # idle polling costs a few ms a second; a search a whole core
        twice += 1  # the fenced worker went on computing its old claim

    jobs.submit(JOBS_BETWEEN_FAULTS)
    service.proxy.drop()
    time.sleep(5.0)
    service.proxy.restore()
    t = time.monotonic()
    _until(lambda: httpx.get(f"{service.url}/v1/jobs?limit=1", timeout=10).status_code == 200)
    recovered["database away 5 s: /v1/jobs 200 again"] = time.monotonic() - t
    done = sum(s == "succeeded" for s in jobs.states().values())
    _until(lambda: sum(s == "succeeded" for s in jobs.states().values()) > done, 180)
    recovered["database away 5 s: next job completed"] = time.monotonic() - t

    jobs.submit(JOBS_BETWEEN_FAULTS)
    service.proxy.stall()
    t = time.monotonic()
    stalled = httpx.get(f"{service.url}/v1/jobs?limit=1", timeout=60)
    recovered[f"database stalls: answered {stalled.status_code} after"] = time.monotonic() - t
    time.sleep(5.0)
    service.proxy.resume()
    t = time.monotonic()
    _until(lambda: httpx.get(f"{service.url}/v1/jobs?limit=1", timeout=30).status_code == 200)
    recovered["database stalled 5 s: /v1/jobs 200 again"] = time.monotonic() - t
    return recovered, twice


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def _fast(url: str, n: int) -> list[float]:
    out = []
    with httpx.Client(timeout=60) as http:
        for _ in range(n):
            t = time.perf_counter()
            assert http.post(f"{url}/v1/simulate", json=SCENARIO).status_code == 200
            out.append(time.perf_counter() - t)
    return out


def abandoned(service: Service) -> tuple[float, float]:
    """p99 of a fast simulate, idle and right after rounds of abandoned slow calls, s."""
    _fast(service.url, 20)  # warm
    idle = _fast(service.url, IDLE_SAMPLES)
    slow = dict(PROBLEM, method="optuna", max_evaluations=1_000_000, time_limit=10.0)
    loaded: list[float] = []
    for _ in range(ROUNDS):

        def give_up() -> None:
            try:
                httpx.post(f"{service.url}/v1/optimize", json=slow, timeout=1.0)
            except httpx.HTTPError:
                pass

        threads = [threading.Thread(target=give_up) for _ in range(ABANDONING)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        after = _fast(service.url, FAST_PER_ROUND)
        print("   round: first fast calls " + " ".join(f"{x * 1e3:.0f}" for x in after[:4]) + " ms")
        loaded += after
    return _pct(idle, 0.99), _pct(loaded, 0.99)


def slow_readers(service: Service) -> tuple[tuple[int, int], tuple[int, int], int]:
    """While `READERS` read the largest series the cap allows slowly: the peak resident
    memory of the server's own process (which holds the answers), and the peak proportional
    memory (PSS: pages shared after a fork counted once) of it and all its processes, bytes,
    before and during; and the bytes each reader read."""
    twin = dict(SCENARIO["subsystems"][0], position=SCENARIO["beam"]["length"] / 4)
    scenario = dict(SCENARIO, subsystems=[SCENARIO["subsystems"][0], twin])
    samples = 1_000_000 // (2 + 6 * 2)  # DVATUNE_MAX_SERIES_VALUES, the default
    request = json.dumps(scenario).encode()
    head = (
        f"POST /v1/simulate?samples={samples} HTTP/1.1\r\nHost: x\r\nContent-Type: "
        f"application/json\r\nContent-Length: {len(request)}\r\nConnection: close\r\n\r\n"
    ).encode()
    peaks = [0, 0]
    got: list[int] = []
    done = threading.Event()

    def read() -> None:
        with socket.create_connection(("127.0.0.1", service.port)) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 64 * 1024)
            s.sendall(head + request)
            n = 0
            while chunk := s.recv(16 * 1024):
                n += len(chunk)
                time.sleep(len(chunk) / READ_RATE)
            got.append(n)

    def watch() -> None:
        while not done.is_set():
            peaks[0] = max(peaks[0], root.memory_info().rss)
            peaks[1] = max(peaks[1], _pss(root))
            time.sleep(0.1)

    root = psutil.Process(service.proc.pid)
    before = root.memory_info().rss, _pss(root)
    threads = [threading.Thread(target=read) for _ in range(READERS)]
    watcher = threading.Thread(target=watch)
    watcher.start()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    done.set()
    watcher.join()
    return before, (peaks[0], peaks[1]), int(statistics.mean(got))


def _pss(root: psutil.Process) -> int:
    """Proportional memory of `root` and all its processes, bytes."""
    total = 0
    for p in [root, *root.children(recursive=True)]:
        try:
            total += p.memory_full_info().pss
        except psutil.Error:
            pass
    return total


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        service = Service(Path(tmp))
        try:
            jobs = Jobs(service)
            recovered, twice = faults(service, jobs)
            _until(
                lambda: all(
                    s in ("succeeded", "failed", "cancelled") for s in jobs.states().values()
                ),
                600,
            )
            states = jobs.states()
            engine = sa.create_engine(ADMIN.rsplit("/", 1)[0] + f"/{DATABASE}")
            with engine.connect() as c:
                rows = c.execute(sa.text("SELECT count(*) FROM dvatune_jobs")).scalar_one()
            engine.dispose()
            print("1. faults under a stream of jobs (PostgreSQL behind a proxy, lease 2 s)")
            for what, seconds in recovered.items():
                print(f"   {what:<58s} {seconds:6.2f} s")
            completed = sum(s == "succeeded" for s in states.values())
            print(
                f"   jobs submitted {len(jobs.ids)}, completed {completed}, "
                f"lost {len(jobs.ids) - completed} (target 0), stored twice "
                f"{rows - len(jobs.ids)} (0), run twice at once {twice} (0)"
            )

            idle, loaded = abandoned(service)
            print("2. fast simulate while slow calls are abandoned")
            print(
                f"   p99 idle {idle * 1e3:.1f} ms, after abandoned calls {loaded * 1e3:.1f} ms: "
                f"{loaded / idle:.2f} x (target <= 2 x)"
            )

            (server0, tree0), (server, tree), size = slow_readers(service)
            print(
                f"3. {READERS} slow readers of a {size / 2**20:.1f} MiB series"
                f" at {READ_RATE // 1024} KiB/s"
            )
            print(
                f"   server process RSS {server0 / 2**20:.0f} MiB before, peak"
                f" {server / 2**20:.0f} MiB (target < 1024 MiB); the server and all its"
                f" processes PSS {tree0 / 2**20:.0f} MiB before, peak {tree / 2**20:.0f} MiB"
            )
        finally:
            service.stop()


if __name__ == "__main__":
    main()
