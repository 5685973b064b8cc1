"""Leases: how a running job shows it is alive, and how its process follows its parent.

A job in the store is running while its process renews its lease (`JobStore.heartbeat`)
well within the service's ``job_lease`` seconds; a job silent for longer lost its process
and `JobStore.recover` queues it again. The leases are fenced: each claim is numbered
(`Job.attempts`), and a renewal, a progress report or an end by any other claim than the
one holding the job changes nothing and tells its process to stop. Two pieces, used by the
service's workers and by a catalogue run alike:

- `renewing`: a thread that renews the leases of the jobs a process has under way, every
  third of the lease, and reports a cancel request;
- `follow_parent`: a thread that ends the process (exit status 3) as soon as its parent is
  gone, even killed by SIGKILL, so that its jobs' leases expire and run again elsewhere.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from service.jobs.store import Job, JobStore

#: Seconds between two looks at the parent process.
PARENT_POLL = 0.5
#: Exit status of a process whose parent is gone.
ORPHANED = 3


@contextmanager
def renewing(
    store: JobStore,
    lease: float,
    jobs: Callable[[], Iterable[Job]],
    cancelled: Callable[[str], None] = lambda job_id: None,
) -> Iterator[None]:
    """Within the block, renew the lease of every job `jobs()` gives (as the claim its
    snapshot names: `Job.attempts`), every third of `lease` seconds; `cancelled(job_id)` is
    called for a job whose cancel was asked or that another claim holds now."""
    done = threading.Event()

    def beat() -> None:
        while not done.wait(lease / 3):
            for job in list(jobs()):
                if not store.heartbeat(job.id, attempt=job.attempts):
                    cancelled(job.id)

    thread = threading.Thread(target=beat, daemon=True, name="dvatune-leases")
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def follow_parent(parent: int) -> None:
    """End this process (status `ORPHANED`) once process `parent` is no longer its parent."""

    def watch() -> None:
        while os.getppid() == parent:
            threading.Event().wait(PARENT_POLL)
        os._exit(ORPHANED)  # the parent is gone: leave the jobs to their leases' expiry

    threading.Thread(target=watch, daemon=True, name="dvatune-parent").start()
