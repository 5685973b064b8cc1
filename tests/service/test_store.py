"""One contract suite for every job store backend: SQLite and PostgreSQL."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import sqlalchemy as sa

from service.jobs.store import (
    DEFAULT_TENANT,
    IDLE_IN_TRANSACTION_TIMEOUT,
    STATEMENT_TIMEOUT,
    IdempotencyConflict,
    InvalidQueryError,
    JobState,
    JobStore,
    QuotaExceeded,
    canonical_hash,
    reuse_key,
)

#: The PostgreSQL-backed tests share one database: under pytest-xdist they run on one
#: worker (`--dist loadgroup`), one at a time.
pytestmark = pytest.mark.xdist_group("postgresql")

POSTGRES = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
BODY = {"scenarios": [], "method": "optuna", "seed": 1}


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[JobStore]:
    url = f"sqlite:///{tmp_path / 'jobs.db'}" if request.param == "sqlite" else POSTGRES
    s = JobStore(url)
    if request.param == "postgresql":
        with s.engine.begin() as c:
            c.execute(sa.text("DELETE FROM dvatune_jobs"))
    yield s
    s.close()


def test_submit_and_get_snapshot(store: JobStore) -> None:
    job = store.submit(BODY)
    assert job.state is JobState.queued and job.request == BODY and len(job.id) >= 20
    again = store.get(job.id)
    assert again == job
    with pytest.raises(AttributeError):
        job.state = JobState.running  # type: ignore[misc]
    assert store.get("nope") is None


def test_idempotency_key(store: JobStore) -> None:
    a = store.submit(BODY, idempotency_key="k1")
    b = store.submit(dict(reversed(list(BODY.items()))), idempotency_key="k1")  # same body
    assert a.id == b.id
    with pytest.raises(IdempotencyConflict):
        store.submit({**BODY, "seed": 2}, idempotency_key="k1")
    assert store.submit(BODY).id != a.id  # no key: a new job


def test_claim_is_fifo_and_exclusive(store: JobStore) -> None:
    ids = [store.submit({**BODY, "seed": i}).id for i in range(20)]
    got: list[str] = []
    lock = threading.Lock()

    def worker() -> None:
        while (job := store.claim()) is not None:
            with lock:
                got.append(job.id)

    threads = [threading.Thread(target=worker) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(got) == sorted(ids) and len(set(got)) == len(ids)
    assert all(store.get(i).state is JobState.running for i in ids)  # type: ignore[union-attr]


def test_progress_and_success(store: JobStore) -> None:
    job = store.submit(BODY)
    assert store.claim().id == job.id  # type: ignore[union-attr]
    assert store.progress(job.id, 40, 0.5) is True
    mid = store.get(job.id)
    assert mid is not None and (mid.evaluations, mid.best) == (40, 0.5)
    done = store.succeed(job.id, {"objective": 0.25})
    assert done.state is JobState.succeeded and done.result == {"objective": 0.25}
    assert store.progress(job.id, 99, 0.1) is True and store.get(job.id).evaluations == 40  # type: ignore[union-attr]


def test_failure_keeps_the_error(store: JobStore) -> None:
    job = store.submit(BODY)
    store.claim()
    failed = store.fail(job.id, "ValueError: bad")
    assert failed.state is JobState.failed and failed.error == "ValueError: bad"
    assert failed.result is None


def test_cancel_queued_and_running(store: JobStore) -> None:
    queued = store.submit(BODY)
    assert store.cancel(queued.id).state is JobState.cancelled  # type: ignore[union-attr]
    running = store.submit({**BODY, "seed": 5})
    assert store.claim().id == running.id  # type: ignore[union-attr]
    assert store.cancel(running.id).cancel_requested  # type: ignore[union-attr]
    assert store.progress(running.id, 10, 1.0) is False  # the worker is told to stop
    end = store.succeed(running.id, {"objective": 1.0})
    # the best design found before the cancel stays; a job cancelled while queued has none
    assert end.state is JobState.cancelled and end.result == {"objective": 1.0}
    assert store.get(queued.id).result is None  # type: ignore[union-attr]
    assert store.claim() is None


def test_a_transaction_left_open_on_postgresql_does_not_lock_out_the_others() -> None:
    """A process stopped inside a store transaction holds its row locks: PostgreSQL ends the
    idle session after `IDLE_IN_TRANSACTION_TIMEOUT`, so another process's write on the row
    waits that long and goes through, instead of failing after `STATEMENT_TIMEOUT` for as
    long as the holder stays stopped."""
    held, other = JobStore(POSTGRES), JobStore(POSTGRES)
    try:
        job = held.submit(BODY)
        conn = held.engine.connect()
        conn.begin()
        conn.execute(  # the row locked, the transaction left open: a worker stopped inside
            sa.text("UPDATE dvatune_jobs SET attempts = attempts + 1 WHERE id = :id"),
            {"id": job.id},
        )
        assert IDLE_IN_TRANSACTION_TIMEOUT < STATEMENT_TIMEOUT
        assert other.cancel(job.id).state is JobState.cancelled  # type: ignore[union-attr]
        with pytest.raises(sa.exc.DBAPIError, match="idle-in-transaction"):  # the server ended it
            conn.execute(sa.text("SELECT 1"))
        with contextlib.suppress(sa.exc.SQLAlchemyError):
            conn.close()
        assert held.get(job.id).attempts == 0  # type: ignore[union-attr]  # rolled back
        assert held.submit({**BODY, "seed": 9}).state is JobState.queued  # the pool recovers
    finally:
        held.close()
        other.close()


def test_recover_requeues_running_jobs(store: JobStore) -> None:
    a, b = store.submit(BODY), store.submit({**BODY, "seed": 3})
    store.claim()
    store.claim()
    store.cancel(b.id)
    assert store.recover() == 1
    assert store.get(a.id).state is JobState.queued  # type: ignore[union-attr]
    assert store.get(b.id).state is JobState.cancelled  # type: ignore[union-attr]
    again = store.claim()
    assert again is not None and again.id == a.id and again.attempts == 2


def test_leases_are_fenced(store: JobStore) -> None:
    """A worker paused past its lease, whose job another worker claimed since: its renewals,
    progress and end change nothing and tell it to stop; the new claim's end counts."""
    store.submit(BODY)
    old = store.claim()
    assert old is not None and old.attempts == 1
    assert store.recover() == 1  # its lease taken as expired
    new = store.claim()
    assert new is not None and new.id == old.id and new.attempts == 2
    assert store.heartbeat(old.id, attempt=old.attempts) is False
    assert store.progress(old.id, 99, 0.5, attempt=old.attempts) is False
    assert store.heartbeat(new.id, attempt=new.attempts) is True
    assert store.progress(new.id, 10, 0.75, attempt=new.attempts) is True
    late = store.succeed(old.id, {"objective": 0.5}, attempt=old.attempts)
    assert late.state is JobState.running and late.result is None and late.evaluations == 10
    store.fail(old.id, "late", attempt=old.attempts)
    done = store.succeed(new.id, {"objective": 0.75}, attempt=new.attempts)
    assert done.state is JobState.succeeded and done.result == {"objective": 0.75}


def test_recover_leaves_jobs_with_live_leases(store: JobStore) -> None:
    live, dead = store.submit(BODY), store.submit({**BODY, "seed": 4})
    store.claim()
    store.claim()
    time.sleep(0.6)
    assert store.heartbeat(live.id)  # its worker is alive: lease renewed
    assert store.recover(lease=0.5) == 1
    assert store.get(live.id).state is JobState.running  # type: ignore[union-attr]
    assert store.get(dead.id).state is JobState.queued  # type: ignore[union-attr]
    assert store.recover(lease=60.0) == 0
    store.cancel(live.id)
    assert not store.heartbeat(live.id)  # the heartbeat carries the cancel request


def test_take_and_finished_let_a_batch_resume(store: JobStore) -> None:
    digest = reuse_key(BODY)
    assert digest != canonical_hash(BODY)  # the version and accuracy settings are in it
    job = store.submit(BODY, idempotency_key=f"batch:{digest}")
    assert store.finished(digest) is None
    taken = store.take(job.id)
    assert taken.state is JobState.running and taken.attempts == 1
    store.fail(job.id, "boom")
    again = store.take(job.id)  # a failed job is run afresh
    assert again.state is JobState.running and again.attempts == 2 and again.error is None
    store.succeed(job.id, {"objective": 1.0})
    found = store.finished(digest)
    assert found is not None and found.id == job.id and found.result == {"objective": 1.0}
    assert store.take(job.id).state is JobState.succeeded  # a succeeded job is left alone
    with pytest.raises(KeyError):
        store.take("nope")


def test_cursor_pagination(store: JobStore) -> None:
    ids = [store.submit({**BODY, "seed": i}).id for i in range(7)]
    store.cancel(ids[3])
    seen, cursor = [], None
    while True:
        page, cursor = store.list_jobs(limit=3, cursor=cursor)
        seen += [j.id for j in page]
        if cursor is None:
            break
    assert seen == ids
    cancelled, nxt = store.list_jobs(state=JobState.cancelled)
    assert [j.id for j in cancelled] == [ids[3]] and nxt is None
    with pytest.raises(ValueError, match="`cursor`"):
        store.list_jobs(cursor="garbage")
    with pytest.raises(ValueError, match="`limit`"):
        store.list_jobs(limit=0)


def test_survives_reopening(store: JobStore) -> None:
    job = store.submit(BODY, idempotency_key="persist")
    reopened = JobStore(store.url)
    try:
        assert reopened.get(job.id) == job
    finally:
        reopened.close()


def test_a_store_made_before_reuse_keys_is_migrated(tmp_path: Path) -> None:
    """A jobs table without `reuse_key` (dvatune 0.1) gains it; its rows are never reused."""
    url = f"sqlite:///{tmp_path / 'old.db'}"
    engine = sa.create_engine(url)
    with engine.begin() as c:
        c.execute(
            sa.text(
                "CREATE TABLE dvatune_jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id VARCHAR(32) "
                "NOT NULL UNIQUE, state VARCHAR(16) NOT NULL, request TEXT NOT NULL, body_hash "
                "VARCHAR(64) NOT NULL, idempotency_key VARCHAR(200) UNIQUE, evaluations INTEGER "
                "NOT NULL, best FLOAT, result TEXT, error TEXT, cancel_requested BOOLEAN NOT NULL, "
                "attempts INTEGER NOT NULL, created_at DATETIME NOT NULL, updated_at DATETIME "
                "NOT NULL)"
            )
        )
        c.execute(
            sa.text(
                "INSERT INTO dvatune_jobs (id, state, request, body_hash, evaluations, result, "
                "cancel_requested, attempts, created_at, updated_at) VALUES ('old', 'succeeded', "
                "'{}', :h, 1, '{}', 0, 1, '2026-01-01', '2026-01-01')"
            ),
            {"h": canonical_hash(BODY)},
        )
    engine.dispose()
    store = JobStore(url)
    old = store.get("old")
    assert old is not None and old.tenant == DEFAULT_TENANT  # nothing stored is lost
    assert store.get("old", tenant="alice") is None
    assert store.finished(reuse_key(BODY)) is None  # an old result is solved again
    job = store.submit(BODY)
    store.claim()
    store.succeed(job.id, {"objective": 1.0})
    assert store.finished(reuse_key(BODY)).id == job.id  # type: ignore[union-attr]
    store.close()


def test_tenants_see_cancel_and_key_only_their_own_jobs(store: JobStore) -> None:
    a = store.submit(BODY, "k", tenant="alice")
    b = store.submit(BODY, "k", tenant="bob")  # the same key: bob's own job
    assert a.id != b.id and (a.tenant, b.tenant) == ("alice", "bob")
    assert a.idempotency_key == b.idempotency_key == "k"
    assert store.submit(BODY, "k", tenant="alice").id == a.id
    with pytest.raises(IdempotencyConflict):
        store.submit({**BODY, "seed": 9}, "k", tenant="bob")
    plain = store.submit(BODY, "k")  # the default tenant's key, as before tenants
    assert plain.tenant == DEFAULT_TENANT and plain.id not in (a.id, b.id)
    assert store.get(a.id, tenant="bob") is None and store.cancel(a.id, tenant="bob") is None
    assert store.get(a.id, tenant="alice").state is JobState.queued  # type: ignore[union-attr]
    assert [j.id for j in store.list_jobs(tenant="bob")[0]] == [b.id]
    assert {j.id for j in store.list_jobs()[0]} == {a.id, b.id, plain.id}  # the workers' view
    assert store.cancel(a.id, tenant="alice").state is JobState.cancelled  # type: ignore[union-attr]


def test_a_tenant_queue_is_bounded(store: JobStore) -> None:
    first = store.submit(BODY, tenant="alice", max_unfinished=2)
    store.submit({**BODY, "seed": 2}, tenant="alice", max_unfinished=2)
    with pytest.raises(QuotaExceeded, match="`max_queued_jobs` = 2"):
        store.submit({**BODY, "seed": 3}, tenant="alice", max_unfinished=2)
    assert store.submit(BODY, tenant="bob", max_unfinished=2).tenant == "bob"  # its own queue
    assert store.submit(BODY, "k", tenant="alice").tenant == "alice"  # no limit asked
    claimed = store.claim()
    assert claimed is not None and claimed.id == first.id
    with pytest.raises(QuotaExceeded):  # running counts as unfinished
        store.submit({**BODY, "seed": 4}, tenant="alice", max_unfinished=3)
    store.succeed(first.id, {"objective": 1.0})
    assert store.submit({**BODY, "seed": 4}, tenant="alice", max_unfinished=3).tenant == "alice"


@pytest.mark.parametrize(
    "cursor", ["s99999999999999999999", "s\u00b2", "s-1", "s", "s1 ", "zz", "s" + "9" * 19]
)
def test_a_cursor_it_never_returned_is_refused(store: JobStore, cursor: str) -> None:
    """Not a 500: a cursor past a 64-bit row number, or with digits of other scripts."""
    with pytest.raises(InvalidQueryError, match="`cursor`"):
        store.list_jobs(cursor=cursor)


@pytest.mark.parametrize("job_id", ["a\x00b", "x" * 33, "", "../../etc", "é"])
def test_an_id_it_never_returned_is_no_job(store: JobStore, job_id: str) -> None:
    """Not a 500 (a NUL byte used to break PostgreSQL's driver): simply no such job."""
    assert store.get(job_id) is None and store.cancel(job_id) is None
