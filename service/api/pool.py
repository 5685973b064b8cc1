"""The solver process pool behind the synchronous routes, supervised.

- **Bounded**: at most `SolverPool.limit` calls under way or waiting; past it a call is
  refused at once with a 503 and ``Retry-After``, instead of queueing without end behind
  work its clients may long have given up.
- **Replaced when broken**: a child that dies (killed, out of memory) breaks a
  `ProcessPoolExecutor` for good; the pool is replaced by a fresh one, and the call that met
  the broken pool runs again once on it (a 503 with ``Retry-After`` if that breaks too).
- **Tied to its server**: children are forked from a fork server (they never hold the
  server's listening socket) and die with it: ``PR_SET_PDEATHSIG`` on Linux, and a thread
  that watches the server's process everywhere.
"""

from __future__ import annotations

import asyncio
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from starlette.exceptions import HTTPException

from service.jobs.leases import ORPHANED, PARENT_POLL
from service.jobs.workers import settle

T = TypeVar("T")

#: Seconds a client refused for a full or broken pool is told to wait (``Retry-After``).
RETRY_AFTER = 1
#: ``prctl`` option: the signal a process receives when its parent dies (Linux).
PR_SET_PDEATHSIG = 1
#: Modules the fork server imports once, so that every child starts warm.
PRELOAD = ["solver", "optim", "service.api.routes.solver", "service.api.routes.optimiser"]


def start_child(server: int) -> None:
    """Initialise a pool child: `settle`, and die with the server (process `server`)."""
    if sys.platform.startswith("linux"):  # the fork server is our parent: killed with it
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)

    def watch() -> None:  # any platform: the server's pid gone (or reused by another user)
        while True:
            threading.Event().wait(PARENT_POLL)
            try:
                os.kill(server, 0)
            except (ProcessLookupError, PermissionError):
                os._exit(ORPHANED)

    threading.Thread(target=watch, daemon=True, name="dvatune-server-watch").start()
    settle()


class Busy(HTTPException):
    """The pool cannot take the call now: 503 with ``Retry-After``."""

    def __init__(self, detail: str) -> None:
        super().__init__(503, detail, headers={"Retry-After": str(RETRY_AFTER)})


class SolverPool:
    """`workers` solver processes; at most `workers + queue` calls under way or waiting."""

    def __init__(self, workers: int, queue: int) -> None:
        self.workers = workers
        self.limit = workers + queue
        self.replaced = 0  # pools replaced since start
        self._pending = 0
        self._lock = threading.Lock()
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        self._ctx = ctx
        self._pool = self._fresh()

    def _fresh(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self._ctx,
            initializer=start_child,
            initargs=(os.getpid(),),
        )

    async def run(self, fn: Callable[..., T], *args: Any) -> T:
        """`fn(*args)` in a child; `Busy` when the pool is full, or broken twice running."""
        with self._lock:
            if self._pending >= self.limit:
                raise Busy(
                    f"all {self.workers} solver processes are busy and {self.limit - self.workers}"
                    " calls wait; try again shortly"
                )
            self._pending += 1
        loop = asyncio.get_running_loop()
        try:
            for attempt in range(2):
                pool = self._pool
                try:
                    return await loop.run_in_executor(pool, fn, *args)
                except BrokenProcessPool:
                    self._replace(pool)
                    if attempt:
                        raise Busy("a solver process died; try again shortly") from None
            raise AssertionError("unreachable")
        finally:
            with self._lock:
                self._pending -= 1

    def _replace(self, broken: ProcessPoolExecutor) -> None:
        """A fresh pool in place of `broken` (once, however many calls met it)."""
        with self._lock:
            if self._pool is not broken:
                return
            self._pool = self._fresh()
            self.replaced += 1
        broken.shutdown(wait=False, cancel_futures=True)

    @property
    def pending(self) -> int:
        """Calls under way or waiting."""
        return self._pending

    def healthy(self) -> bool:
        """Whether the current pool can take work (not broken; its children alive)."""
        pool = self._pool
        if getattr(pool, "_broken", False):
            return False
        procs = getattr(pool, "_processes", None) or {}
        return all(p.is_alive() for p in procs.values())

    def shutdown(self) -> None:
        """Stop the children (their calls are abandoned)."""
        self._pool.shutdown(wait=True, cancel_futures=True)
