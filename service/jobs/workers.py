"""Job workers: processes that pull queued jobs from the store and run them."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable

import sqlalchemy as sa

from optim import DesignProblem, DesignResult, Status, optimize
from optim.errors import OptimError
from service.jobs.leases import follow_parent, renewing
from service.jobs.store import JobStore
from solver.errors import SolverError

#: Seconds between polls of an empty queue.
POLL = 0.2
#: Seconds between progress writes of a running job.
REPORT = 0.5
#: Longest wait (s) between two tries of a store that does not answer (doubling from `POLL`).
MAX_BACKOFF = 5.0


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
    Every update carries the claim's attempt number (a fenced lease): a worker paused past
    its lease, whose job another claimed since, stops at its next update and writes nothing.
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
            try:
                if not store.progress(job.id, evaluations, best, attempt=job.attempts):
                    stop.set()
            except sa.exc.SQLAlchemyError:  # a report lost to a store briefly away: go on
                traceback.print_exc()
        return stop.is_set()

    with renewing(store, lease, lambda: [job], lambda _: stop.set()):
        try:
            problem = DesignProblem.model_validate(job.request)
            result = optimize(problem, progress=progress)
            if stop.is_set():  # cancelled: the best design found so far is the job's result
                result = cancelled(result)
            body = result.model_dump(mode="json")
            retrying(lambda: store.succeed(job.id, body, attempt=job.attempts))
        except sa.exc.SQLAlchemyError:
            raise  # the store, not the job: its lease expires and it runs again (`work`)
        except (SolverError, OptimError) as exc:  # the problem's own refusal: the job's error
            store.fail(job.id, str(exc), attempt=job.attempts)
        except Exception:  # a job's failure must not take the worker down, nor show internals
            traceback.print_exc()
            internal = "internal error while optimising; the server's log has the trace"
            store.fail(job.id, internal, attempt=job.attempts)
    return True


#: Tries of a job's final write, and the first wait between them (doubled each time), s.
WRITE_TRIES, WRITE_BACKOFF = 6, 0.5


def retrying(write: Callable[[], object]) -> None:
    """`write()`, tried again with exponential backoff while the store is away (about 15 s
    in all); a result is not computed again for a store that blinked. Raises the last
    error: the job's lease then expires and it runs again."""
    pause = WRITE_BACKOFF
    for attempt in range(WRITE_TRIES):
        try:
            write()
            return
        except sa.exc.SQLAlchemyError:
            if attempt == WRITE_TRIES - 1:
                raise
            traceback.print_exc()
            time.sleep(pause)
            pause *= 2


def cancelled(result: DesignResult) -> DesignResult:
    """`result` of a search stopped by a cancel: status budget_exhausted, message "cancelled"."""
    status = result.status
    if status in (Status.converged, Status.not_converged, Status.no_benefit):
        status = Status.budget_exhausted
    message = result.message.removeprefix("stopped on request").lstrip("; ")
    return result.model_copy(
        update={"status": status, "message": "cancelled" + (f"; {message}" if message else "")}
    )


def work(url: str, parent: int, lease: float) -> None:
    """Worker process body: run jobs from the store at `url` until SIGTERM, after its job.

    The stop is a signal, not an event shared between processes: a worker killed while it
    waits on a shared event leaves the event's lock counting it, and the next ``set`` hangs.
    A worker whose server died (even by SIGKILL) exits too (`follow_parent`): its job's
    lease then expires and the job runs again, once, on a live server.
    """
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    settle()
    follow_parent(parent)
    store = JobStore(url)
    pause = POLL
    try:
        while not stop.is_set():
            try:
                busy = run_one(store, lease)
            except sa.exc.SQLAlchemyError:  # the store is away: wait longer each time
                traceback.print_exc()
                stop.wait(pause)
                pause = min(2 * pause, MAX_BACKOFF)
                continue
            pause = POLL
            if not busy:
                stop.wait(POLL)
    finally:
        store.close()


class Workers:
    """`count` worker processes on the store at `url`, renewing job leases of `lease` s."""

    def __init__(self, url: str, count: int, lease: float = 30.0) -> None:
        self._ctx = mp.get_context("spawn")
        self._args = (url, os.getpid(), lease)
        self._stopping = False
        self.procs = [self._process(i) for i in range(count)]
        self.restarted = 0  # workers replaced since start

    def _process(self, i: int) -> mp.process.BaseProcess:
        return self._ctx.Process(target=work, args=self._args, daemon=True, name=f"dvatune-{i}")

    def start(self) -> None:
        """Start every worker."""
        for p in self.procs:
            p.start()

    def revive(self) -> int:
        """Replace every worker that died (its job, if any, runs again once its lease
        expires); the number replaced."""
        if self._stopping:
            return 0
        dead = [i for i, p in enumerate(self.procs) if p.exitcode is not None]
        for i in dead:
            self.procs[i] = self._process(i)
            self.procs[i].start()
        self.restarted += len(dead)
        return len(dead)

    def shutdown(self, timeout: float = 10.0) -> None:
        """Ask the workers to stop after their job (SIGTERM); kill those that do not, within
        `timeout` s each (their jobs run again once their leases expire)."""
        self._stopping = True
        for p in self.procs:
            if p.is_alive():
                p.terminate()
        for p in self.procs:
            p.join(timeout)
            if p.is_alive():
                p.kill()
                p.join()
