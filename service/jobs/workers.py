"""Job workers: processes that pull queued jobs from the store and run them."""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
import traceback
from multiprocessing.synchronize import Event

from optim import DesignProblem, DesignResult, Status, optimize
from service.jobs.leases import follow_parent, renewing
from service.jobs.store import JobStore

#: Seconds between polls of an empty queue.
POLL = 0.2
#: Seconds between progress writes of a running job.
REPORT = 0.5


def settle() -> None:
    """Ready a solver process: BLAS on one thread, start-up objects out of the collector's way.

    Each solver process does one computation at a time and the parallelism is the processes:
    BLAS threads on top of them only contend for the cores (bench/batch.py: 2.03x from 1 to 2
    workers with one thread each, 1.57x with BLAS's default of one thread per core). The
    modules imported at start-up (casadi, optuna, cvxpy, ...) make a full garbage collection
    cost about 55 ms; `gc.freeze` leaves them out of every later one. The server calls it too.
    """
    import gc

    import scipy.integrate
    import scipy.linalg  # noqa: F401 (load every BLAS the solver uses, then limit them all)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    gc.collect()
    gc.freeze()


def run_one(store: JobStore, lease: float = 30.0) -> bool:
    """Claim and run one job; False when the queue was empty.

    While the job runs, its lease is renewed every third of `lease` seconds and a cancel
    request stops it at its next progress report, keeping its best design (`cancelled`).
    """
    job = store.claim()
    if job is None:
        return False
    last = 0.0
    stop = threading.Event()

    def progress(evaluations: int, best: float) -> bool:
        nonlocal last
        now = time.monotonic()
        if now - last >= REPORT:
            last = now
            if not store.progress(job.id, evaluations, best):
                stop.set()
        return stop.is_set()

    with renewing(store, lease, lambda: [job.id], lambda _: stop.set()):
        try:
            problem = DesignProblem.model_validate(job.request)
            result = optimize(problem, progress=progress)
            if stop.is_set():  # cancelled: the best design found so far is the job's result
                result = cancelled(result)
            store.succeed(job.id, result.model_dump(mode="json"))
        except Exception as exc:  # a job's failure must not take the worker down
            store.fail(job.id, f"{type(exc).__name__}: {exc}")
            traceback.print_exc()
    return True


def cancelled(result: DesignResult) -> DesignResult:
    """`result` of a search stopped by a cancel: status budget_exhausted, message "cancelled"."""
    status = result.status
    if status in (Status.converged, Status.not_converged, Status.no_benefit):
        status = Status.budget_exhausted
    message = result.message.removeprefix("stopped on request").lstrip("; ")
    return result.model_copy(
        update={"status": status, "message": "cancelled" + (f"; {message}" if message else "")}
    )


def work(url: str, stop: Event, parent: int, lease: float) -> None:
    """Worker process body: run jobs from the store at `url` until `stop` is set.

    A worker whose server died (even by SIGKILL) exits too (`follow_parent`): its job's
    lease then expires and the job runs again, once, on a live server.
    """
    settle()
    follow_parent(parent)
    store = JobStore(url)
    try:
        while not stop.is_set():
            if not run_one(store, lease):
                stop.wait(POLL)
    finally:
        store.close()


class Workers:
    """`count` worker processes on the store at `url`, renewing job leases of `lease` s."""

    def __init__(self, url: str, count: int, lease: float = 30.0) -> None:
        ctx = mp.get_context("spawn")
        self.stop = ctx.Event()
        self.procs = [
            ctx.Process(
                target=work,
                args=(url, self.stop, os.getpid(), lease),
                daemon=True,
                name=f"dvatune-{i}",
            )
            for i in range(count)
        ]

    def start(self) -> None:
        """Start every worker."""
        for p in self.procs:
            p.start()

    def shutdown(self, timeout: float = 10.0) -> None:
        """Ask the workers to stop after their job; terminate those that do not."""
        self.stop.set()
        for p in self.procs:
            p.join(timeout)
            if p.is_alive():
                p.terminate()
                p.join()
