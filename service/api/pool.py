"""The solver process pool behind the synchronous routes, supervised (on `pebble`).

- **Bounded**: at most `SolverPool.limit` calls under way or waiting; past it a call is
  refused at once with a 503 and ``Retry-After``, instead of queueing without end behind
  work its clients may long have given up.
- **Cancelled when abandoned**: a call whose client has gone, or that has not ended by its
  deadline, is stopped. Waiting, it is dropped. Running, it is asked to stop (a flag in
  shared memory that the solver polls with its clock and the optimiser at every
  evaluation: `solver.integrate.stop_when`), and if it has not within `COOPERATIVE` s its
  process is killed and replaced; so no abandoned work holds a process.
- **Replaced when dead**: a child that dies (killed, out of memory) is replaced; only the
  call it was running fails, and that call runs again once (a 503 with ``Retry-After`` if
  it dies again). A pool that gives up (`pebble` does when a child dies idle) is replaced
  whole, by the next call or by `revive` (the server's sweep, every 2 s), whichever first.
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
from collections.abc import Awaitable, Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar, cast

from pebble import ProcessExpired, ProcessPool
from starlette.exceptions import HTTPException

from service.jobs.leases import ORPHANED, PARENT_POLL

T = TypeVar("T")

#: Seconds a client refused for a full pool or a dead process is told to wait (``Retry-After``).
RETRY_AFTER = 1
#: ``prctl`` option: the signal a process receives when its parent dies (Linux).
PR_SET_PDEATHSIG = 1
#: Modules the fork server imports once, so that every child starts warm (`warmup` runs the
#: solver's compiled kernels once).
PRELOAD = [
    "solver",
    "optim",
    "service.api.routes.solver",
    "service.api.routes.optimiser",
    "service.api.warmup",
]
#: Seconds a running call that is asked to stop has to end before its process is killed.
COOPERATIVE = 1.0
#: The status of a call whose client closed its connection (nginx's convention; never seen
#: by that client, only in the access log).
CLIENT_CLOSED = 499


#: In a child: the flags, one per process slot, that ask its call to stop (`start_child`).
_FLAGS: Any = None


def start_child(server: int, flags: Any) -> None:
    """Initialise a pool child (forked ready: `service.api.warmup` ran in the fork server):
    die with the server (process `server`).

    SIGTERM, which pebble sends to stop a call, ends the child at once (the default action):
    pebble's own handler waits for the interpreter, which a kernel in compiled code keeps
    for up to 3 s before pebble kills it anyway. A stopped call has nothing to clean up.
    """
    global _FLAGS
    _FLAGS = flags
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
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


class Abandoned(BaseException):
    """Raised in a child by `leave_if_asked`: nothing is left to do for a stopped call, not
    even the epilogue an ``except Exception`` would run (a BaseException passes those)."""


def leave_if_asked(*_: object) -> bool:
    """A progress callback for the optimisers: raises `Abandoned` once the server asks the
    call to stop; otherwise False (go on)."""
    from solver.integrate import stop_asked

    if stop_asked():
        raise Abandoned
    return False


def stoppable(slot: int, fn: Callable[..., T], args: tuple[Any, ...]) -> T | None:
    """`fn(*args)` in a child, stopped early once the server sets its slot's flag (None
    then: nobody reads the result)."""
    from solver.integrate import stop_when

    with stop_when(lambda: bool(_FLAGS[slot])):
        try:
            return fn(*args)
        except Abandoned:
            return None


class Busy(HTTPException):
    """The pool cannot take the call now: 503 with ``Retry-After``."""

    def __init__(self, detail: str) -> None:
        super().__init__(503, detail, headers={"Retry-After": str(RETRY_AFTER)})


class Overdue(HTTPException):
    """The call did not end by its deadline and was stopped: 504."""

    def __init__(self, seconds: float) -> None:
        super().__init__(
            504,
            f"the computation did not end within {seconds:g} s (its time limit and the "
            "service's grace, its wait for a solver process included) and was stopped",
        )


class SolverPool:
    """`workers` solver processes; at most `workers + queue` calls under way or waiting."""

    def __init__(self, workers: int, queue: int) -> None:
        self.workers = workers
        self.limit = workers + queue
        self.stopped = 0  # calls stopped since start: their client gone or past their deadline
        self.lost = 0  # calls whose process died under them
        self._pending = 0
        self._lock = threading.Lock()
        self._slots = asyncio.Semaphore(workers)  # free processes
        self._free = list(range(workers))  # their slots' numbers
        self.replaced = 0  # pools replaced since start
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        self._ctx = ctx
        self._flags = ctx.RawArray("b", workers)  # per slot: 1 asks its call to stop
        self._pool = self._fresh()

    def _fresh(self) -> ProcessPool:
        return ProcessPool(
            max_workers=self.workers,
            initializer=start_child,
            initargs=(os.getpid(), self._flags),
            context=self._ctx,
        )

    async def run(
        self,
        fn: Callable[..., T],
        *args: Any,
        within: float | None = None,
        gone: Callable[[], Awaitable[object]] | None = None,
    ) -> T:
        """`fn(*args)` in a child.

        Parameters
        ----------
        within
            Seconds (from now) the call may take, waiting included; past them it is stopped
            and `Overdue` raised. None: no deadline.
        gone
            Returns once the caller has gone (its client closed the connection); the call is
            then stopped and an ``HTTPException`` 499 raised.

        Raises `Busy` when the pool is full, or when the call's process dies twice.
        """
        with self._lock:
            if self._pending >= self.limit:
                raise Busy(
                    f"all {self.workers} solver processes are busy and {self.limit - self.workers}"
                    " calls wait; try again shortly"
                )
            self._pending += 1
        loop = asyncio.get_running_loop()
        deadline = None if within is None else loop.time() + within
        left = asyncio.ensure_future(gone()) if gone else None
        try:
            # the call waits here, not in pebble's queue: pebble hands a queued call to its
            # processes' pipe before one is free, and cancelling it there costs a process
            take = asyncio.ensure_future(self._slots.acquire())
            try:
                await self._first(take, left, deadline, within)
            except BaseException:
                if not take.cancel() and not take.cancelled() and take.exception() is None:
                    self._slots.release()  # it took the slot as it was stopped
                raise
            slot = self._free.pop()
            try:
                await asyncio.sleep(0)  # a client gone with others is seen gone now
                return await self._attempts(slot, fn, args, left, deadline, within)
            finally:
                self._free.append(slot)
                self._slots.release()
        finally:
            with self._lock:
                self._pending -= 1
            if left:
                left.cancel()

    async def _attempts(
        self,
        slot: int,
        fn: Callable[..., T],
        args: tuple[Any, ...],
        left: asyncio.Future[object] | None,
        deadline: float | None,
        within: float | None,
    ) -> T:
        """`fn(*args)` in a child, run again once if its process dies."""
        for attempt in range(2):
            pool = self._pool
            if left and left.done():  # gone while it waited: a process would be lost to it
                raise self._stopped(gone=True, within=within)
            try:
                self._flags[slot] = 0
                try:
                    future = pool.schedule(stoppable, (slot, fn, args))
                except RuntimeError as exc:  # the pool is no longer active
                    raise BrokenProcessPool(str(exc)) from exc
                # None only for a call asked to stop, which is never returned
                result = cast("asyncio.Future[T]", asyncio.wrap_future(future))
                try:
                    return await self._first(result, left, deadline, within)
                finally:
                    if not future.done():
                        self._flags[slot] = 1  # ask; then kill if it does not end in time
                        await asyncio.wait([result], timeout=COOPERATIVE)
                        future.cancel()  # a no-op once done
                    if result.done() and not result.cancelled():
                        result.exception()  # seen: a stopped call's error is nobody's
            except (ProcessExpired, BrokenProcessPool):
                self.lost += 1
                if not pool.active:
                    self._replace(pool)
                if attempt:
                    raise Busy("a solver process died; try again shortly") from None
        raise AssertionError("unreachable")

    async def _first(
        self,
        work: asyncio.Future[T],
        left: asyncio.Future[object] | None,
        deadline: float | None,
        within: float | None,
    ) -> T:
        """`work`'s result, unless the caller goes (499) or the deadline passes (`Overdue`)
        first."""
        loop = asyncio.get_running_loop()
        timeout = None if deadline is None else max(deadline - loop.time(), 0.0)
        done, _ = await asyncio.wait(
            [work] + ([left] if left else []), timeout=timeout, return_when=asyncio.FIRST_COMPLETED
        )
        if work in done:
            return work.result()
        raise self._stopped(gone=bool(left and left in done), within=within)

    def _stopped(self, *, gone: bool, within: float | None) -> HTTPException:
        """Count a stopped call; the error it answers: 499 when its client has gone, else
        `Overdue`."""
        self.stopped += 1
        if gone:
            return HTTPException(CLIENT_CLOSED, "the client closed the connection")
        return Overdue(within or 0.0)

    def _replace(self, broken: ProcessPool) -> None:
        """A fresh pool in place of `broken` (once, however many calls met it)."""
        with self._lock:
            if self._pool is not broken:
                return
            self._pool = self._fresh()
            self.replaced += 1
        broken.stop()

    def revive(self) -> bool:
        """Replace the pool if it gave up; whether it did."""
        pool = self._pool
        if pool.active:
            return False
        self._replace(pool)
        return True

    @property
    def pending(self) -> int:
        """Calls under way or waiting."""
        return self._pending

    def healthy(self) -> bool:
        """Whether the pool takes work: a child that dies under a call is replaced at once; a
        pool that gave up is replaced by `revive` or the next call."""
        return bool(self._pool.active)

    def shutdown(self) -> None:
        """Stop the children (their calls are abandoned)."""
        self._pool.stop()
        self._pool.join()
