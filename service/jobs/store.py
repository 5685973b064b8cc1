"""Persistent job store on SQLAlchemy: SQLite by default, PostgreSQL by URL.

Contract (the same for every backend, tested by one suite):

- `submit` stores a queued job; with an idempotency key, the same key and body return the
  same job, the same key with another body raises `IdempotencyConflict`.
- `claim` moves the oldest queued job to running atomically: two workers never get one job.
- `progress`, `succeed`, `fail` act only on running jobs; `cancel` ends a queued job at once
  and asks a running one to stop (`cancel_requested`), which its worker then ends as
  cancelled, keeping as its result the best design found before the cancel. A job cancelled
  while queued has no result.
- `recover` puts jobs whose lease expired (their worker died) back in the queue: nothing
  submitted is lost, and several servers can share one store.
- `finished` finds a succeeded job by its `reuse_key` (the canonical hash of its request,
  dvatune's version and the solver's accuracy settings), and `take` moves any
  unfinished job straight to running: together they let a batch run (``dvatune batch``) share
  the service's history and resume where a killed run stopped.
- What leaves the store is a frozen `Job` snapshot; listing is cursor-paginated in
  submission order.
- Every job has a `tenant`. With `tenant=` given, `get`, `cancel` and `list_jobs` see only
  that tenant's jobs, an idempotency key is the tenant's own, and `submit` with
  `max_unfinished` refuses (`QuotaExceeded`) a tenant with that many jobs queued or running.
  Jobs stored before tenants belong to `DEFAULT_TENANT`.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import sqlalchemy as sa

from service.jobs.state import JobState

#: Largest page of `list_jobs`.
MAX_PAGE = 500


class InvalidQueryError(ValueError):
    """A listing's `limit` or `cursor` that the store cannot use (named in the message)."""


#: The tenant of jobs submitted without one, and of jobs stored before tenants.
DEFAULT_TENANT = "default"


class QuotaExceeded(Exception):  # noqa: N818 (the contract's word)
    """The tenant has as many unfinished jobs as it may."""


class StoreStalledError(TimeoutError):
    """A store call that did not return within its caller's deadline: the database accepted
    the connection but answers nothing (a hung server, a stalled network)."""


class IdempotencyConflict(Exception):  # noqa: N818 (the contract's word)
    """The idempotency key was used before with another request body."""


@dataclass(frozen=True)
class Job:
    """Immutable snapshot of a stored job."""

    id: str
    tenant: str
    state: JobState
    request: dict[str, Any]
    idempotency_key: str | None
    evaluations: int
    best: float | None
    result: dict[str, Any] | None
    error: str | None
    cancel_requested: bool
    attempts: int
    created_at: datetime
    updated_at: datetime


_meta = sa.MetaData()
_jobs = sa.Table(
    "dvatune_jobs",
    _meta,
    sa.Column("seq", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("id", sa.String(32), nullable=False, unique=True),
    sa.Column("state", sa.String(16), nullable=False, index=True),
    sa.Column("request", sa.Text, nullable=False),
    sa.Column("body_hash", sa.String(64), nullable=False, index=True),
    # the body, dvatune's version and the solver's accuracy settings: what makes a stored
    # result reusable (`finished`); null on rows from before it existed, never reused
    sa.Column("reuse_key", sa.String(64), index=True),
    # unique per tenant: stored as `_scoped` (the key alone for the default tenant)
    sa.Column("idempotency_key", sa.String(300), unique=True),
    sa.Column("tenant", sa.String(64), nullable=False, index=True, default=DEFAULT_TENANT),
    sa.Column("evaluations", sa.Integer, nullable=False, default=0),
    sa.Column("best", sa.Float),
    sa.Column("result", sa.Text),
    sa.Column("error", sa.Text),
    sa.Column("cancel_requested", sa.Boolean, nullable=False, default=False),
    sa.Column("attempts", sa.Integer, nullable=False, default=0),
    sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
    sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
)


def canonical_hash(body: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of `body` (sorted keys, no spaces)."""
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def reuse_key(body: dict[str, Any]) -> str:
    """What a stored result of `body` may be reused for: the canonical hash of the body with
    dvatune's version and the solver's accuracy settings, so that an upgrade, or a changed
    tolerance, solves every problem again."""
    import solver  # (here: the client imports this module for its enums, not the solver)

    return canonical_hash(
        {"request": body, "dvatune": solver.__version__, "accuracy": solver.accuracy()}
    )


def _now() -> datetime:
    return datetime.now(UTC)


#: Seconds to connect to the database, and the longest statement (PostgreSQL); SQLite waits
#: this long for a lock.
CONNECT_TIMEOUT = 5
STATEMENT_TIMEOUT = 15
#: Seconds a PostgreSQL session may sit idle inside a transaction before the server ends it,
#: releasing its locks: a store transaction is a few statements, so only a process stopped
#: inside one (a signal, a debugger, a paused VM) waits this long, and every other process's
#: statements on its rows would otherwise fail after `STATEMENT_TIMEOUT` for as long as it
#: stays stopped.
IDLE_IN_TRANSACTION_TIMEOUT = 5
#: Seconds to wait for a free connection of the engine's pool.
POOL_TIMEOUT = 10


def _timeouts(url: str) -> dict[str, Any]:
    """Driver arguments that bound every wait on the database at `url`: connecting, each
    statement and each transaction left idle (on the server), and, for a network that goes
    silent, TCP keepalives and ``tcp_user_timeout`` so that the kernel drops a connection
    nothing acknowledges."""
    if url.startswith("sqlite"):
        return {"timeout": STATEMENT_TIMEOUT}
    if url.startswith("postgresql"):
        return {
            "connect_timeout": CONNECT_TIMEOUT,
            "options": f"-c statement_timeout={STATEMENT_TIMEOUT * 1000}"
            f" -c idle_in_transaction_session_timeout={IDLE_IN_TRANSACTION_TIMEOUT * 1000}",
            "keepalives": 1,
            "keepalives_idle": 10,
            "keepalives_interval": 5,
            "keepalives_count": 3,
            "tcp_user_timeout": STATEMENT_TIMEOUT * 2 * 1000,
        }
    return {}


class JobStore:
    """Jobs in the database at `url` (any SQLAlchemy URL; tables made on first use).

    Thread- and process-safe: every method is one transaction.
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self.engine = sa.create_engine(
            url, connect_args=_timeouts(url), pool_timeout=POOL_TIMEOUT, pool_pre_ping=True
        )
        _meta.create_all(self.engine)
        _migrate(self.engine)

    def close(self) -> None:
        """Release the connection pool."""
        self.engine.dispose()

    def ping(self) -> None:
        """Raise unless the database answers a trivial query (within its timeouts)."""
        with self.engine.connect() as conn:
            conn.execute(sa.text("SELECT 1"))

    # --- writes ------------------------------------------------------------------------
    def submit(
        self,
        request: dict[str, Any],
        idempotency_key: str | None = None,
        *,
        tenant: str = DEFAULT_TENANT,
        max_unfinished: int | None = None,
    ) -> Job:
        """Store a queued job for `request`, or return the one `tenant` stored under the same
        key. Raises `QuotaExceeded` when `tenant` has `max_unfinished` jobs queued or running
        (concurrent submits may each pass the count once)."""
        digest = canonical_hash(request)
        key = None if idempotency_key is None else _scoped(tenant, idempotency_key)
        if key is not None:
            old = self._by("idempotency_key", key)
            if old is not None:
                return self._same_body(old, digest)
        now = _now()
        job_id = secrets.token_urlsafe(18)
        row = {
            "id": job_id,
            "tenant": tenant,
            "state": JobState.queued.value,
            "request": json.dumps(request, allow_nan=False),
            "body_hash": digest,
            "reuse_key": reuse_key(request),
            "idempotency_key": key,
            "evaluations": 0,
            "cancel_requested": False,
            "attempts": 0,
            "created_at": now,
            "updated_at": now,
        }
        try:
            with self.engine.begin() as c:
                if max_unfinished is not None:
                    unfinished = c.execute(
                        sa.select(sa.func.count())
                        .select_from(_jobs)
                        .where(_jobs.c.tenant == tenant, _jobs.c.state.in_(UNFINISHED))
                    ).scalar_one()
                    if unfinished >= max_unfinished:
                        raise QuotaExceeded(
                            f"tenant {tenant!r} has {unfinished} jobs queued or running, as "
                            f"many as it may (`max_queued_jobs` = {max_unfinished})"
                        )
                c.execute(_jobs.insert().values(**row))
        except sa.exc.IntegrityError:  # a concurrent submit won the key
            old = self._by("idempotency_key", key)
            if old is None:
                raise
            return self._same_body(old, digest)
        job = self.get(job_id)
        assert job is not None
        return job

    def _same_body(self, job: Job, digest: str) -> Job:
        with self.engine.connect() as c:
            stored = c.execute(
                sa.select(_jobs.c.body_hash).where(_jobs.c.id == job.id)
            ).scalar_one()
        if stored != digest:
            raise IdempotencyConflict(
                f"idempotency key {job.idempotency_key!r} was used with another request body"
            )
        return job

    def claim(self) -> Job | None:
        """Move the oldest queued job to running and return it (None when the queue is empty)."""
        for _ in range(20):
            with self.engine.begin() as c:
                seq = c.execute(
                    sa.select(_jobs.c.seq)
                    .where(_jobs.c.state == JobState.queued.value)
                    .order_by(_jobs.c.seq)
                    .limit(1)
                ).scalar()
                if seq is None:
                    return None
                done = c.execute(
                    _jobs.update()
                    .where(_jobs.c.seq == seq, _jobs.c.state == JobState.queued.value)
                    .values(
                        state=JobState.running.value,
                        attempts=_jobs.c.attempts + 1,
                        updated_at=_now(),
                    )
                ).rowcount
                if done == 1:
                    job_id = c.execute(sa.select(_jobs.c.id).where(_jobs.c.seq == seq)).scalar_one()
                    break
        else:
            return None
        return self.get(job_id)

    def progress(
        self, job_id: str, evaluations: int, best: float | None, *, attempt: int | None = None
    ) -> bool:
        """Record progress of a running job; False when it should stop: its cancel was asked,
        or (with `attempt`, the `Job.attempts` of its claim) another claim holds it now."""
        best = best if best is not None and math.isfinite(best) else None
        with self.engine.begin() as c:
            held = c.execute(
                _jobs.update()
                .where(_jobs.c.id == job_id, _jobs.c.state == JobState.running.value)
                .where(*_fence(attempt))
                .values(evaluations=evaluations, best=best, updated_at=_now())
            ).rowcount
            asked = c.execute(
                sa.select(_jobs.c.cancel_requested).where(_jobs.c.id == job_id)
            ).scalar()
        return not asked and (attempt is None or held == 1)

    def succeed(self, job_id: str, result: dict[str, Any], *, attempt: int | None = None) -> Job:
        """End a running job with its result; a job whose cancel was asked ends cancelled,
        with the result (the best design found before the cancel). With `attempt`, only the
        claim that holds the job ends it: another's result is dropped."""
        body = json.dumps(result, allow_nan=False)
        return self._end(job_id, JobState.succeeded, attempt, result=body)

    def fail(self, job_id: str, error: str, *, attempt: int | None = None) -> Job:
        """End a running job as failed with an error message (`attempt`: as `succeed`)."""
        return self._end(job_id, JobState.failed, attempt, error=error)

    def _end(self, job_id: str, state: JobState, attempt: int | None, **values: Any) -> Job:
        with self.engine.begin() as c:
            c.execute(
                _jobs.update()
                .where(
                    _jobs.c.id == job_id,
                    _jobs.c.state == JobState.running.value,
                    _jobs.c.cancel_requested.is_(True),
                    *_fence(attempt),
                )
                .values(state=JobState.cancelled.value, updated_at=_now(), **values)
            )
            c.execute(
                _jobs.update()
                .where(_jobs.c.id == job_id, _jobs.c.state == JobState.running.value)
                .where(*_fence(attempt))
                .values(state=state.value, updated_at=_now(), **values)
            )
        job = self.get(job_id)
        if job is None:
            raise KeyError(job_id)
        return job

    def cancel(self, job_id: str, *, tenant: str | None = None) -> Job | None:
        """Cancel a job: a queued one at once, a running one at its next progress report.
        None when there is no such job (of `tenant`, when given)."""
        if _JOB_ID.fullmatch(job_id) is None:
            return None
        mine = [_jobs.c.id == job_id, *_of(tenant)]
        with self.engine.begin() as c:
            c.execute(
                _jobs.update()
                .where(*mine, _jobs.c.state == JobState.queued.value)
                .values(state=JobState.cancelled.value, updated_at=_now())
            )
            c.execute(
                _jobs.update()
                .where(*mine, _jobs.c.state == JobState.running.value)
                .values(cancel_requested=True, updated_at=_now())
            )
        return self.get(job_id, tenant=tenant)

    def take(self, job_id: str) -> Job:
        """Move an unfinished job (queued, running, failed or cancelled) to running, afresh.

        A batch run uses it to run a job itself rather than through the queue, and to run
        again the ones a failed or killed run left behind. A succeeded job is left alone.
        """
        with self.engine.begin() as c:
            c.execute(
                _jobs.update()
                .where(_jobs.c.id == job_id, _jobs.c.state != JobState.succeeded.value)
                .values(
                    state=JobState.running.value,
                    attempts=_jobs.c.attempts + 1,
                    evaluations=0,
                    best=None,
                    error=None,
                    cancel_requested=False,
                    updated_at=_now(),
                )
            )
        job = self.get(job_id)
        if job is None:
            raise KeyError(job_id)
        return job

    def heartbeat(self, job_id: str, *, attempt: int | None = None) -> bool:
        """Renew the lease of a running job; False when it should stop (`progress`)."""
        with self.engine.begin() as c:
            held = c.execute(
                _jobs.update()
                .where(_jobs.c.id == job_id, _jobs.c.state == JobState.running.value)
                .where(*_fence(attempt))
                .values(updated_at=_now())
            ).rowcount
            asked = c.execute(
                sa.select(_jobs.c.cancel_requested).where(_jobs.c.id == job_id)
            ).scalar()
        return not asked and (attempt is None or held == 1)

    def recover(self, lease: float = 0.0) -> int:
        """Requeue running jobs whose lease has expired; how many.

        A running job's worker renews its lease (`heartbeat`, `progress`) well within `lease`
        seconds, so a job silent for longer lost its worker: a server that died, on this
        machine or another one sharing the store. Jobs of live workers are left alone, which
        lets several servers share one store. A dead job whose cancel was asked ends
        cancelled. ``lease=0`` takes every running job (a store nobody else uses).
        """
        stale = _jobs.c.updated_at <= _now() - timedelta(seconds=lease)
        running = _jobs.c.state == JobState.running.value
        with self.engine.begin() as c:
            c.execute(
                _jobs.update()
                .where(running, stale, _jobs.c.cancel_requested.is_(True))
                .values(state=JobState.cancelled.value, updated_at=_now())
            )
            return int(
                c.execute(
                    _jobs.update()
                    .where(running, stale)
                    .values(state=JobState.queued.value, updated_at=_now())
                ).rowcount
            )

    # --- reads -------------------------------------------------------------------------
    def get(self, job_id: str, *, tenant: str | None = None) -> Job | None:
        """Snapshot of one job, or None (also for an id this store never hands out, and for
        another tenant's job when `tenant` is given)."""
        if _JOB_ID.fullmatch(job_id) is None:
            return None
        job = self._by("id", job_id)
        return None if job is None or (tenant is not None and job.tenant != tenant) else job

    def finished(self, key: str) -> Job | None:
        """The latest succeeded job whose request has the `reuse_key` `key`, or None."""
        with self.engine.connect() as c:
            row = (
                c.execute(
                    sa.select(_jobs)
                    .where(_jobs.c.reuse_key == key, _jobs.c.state == JobState.succeeded.value)
                    .order_by(_jobs.c.seq.desc())
                    .limit(1)
                )
                .mappings()
                .first()
            )
        return None if row is None else _snapshot(row)

    def _by(self, column: str, value: Any) -> Job | None:
        with self.engine.connect() as c:
            row = c.execute(sa.select(_jobs).where(_jobs.c[column] == value)).mappings().first()
        return None if row is None else _snapshot(row)

    def list_jobs(
        self,
        state: JobState | None = None,
        limit: int = 50,
        cursor: str | None = None,
        *,
        tenant: str | None = None,
    ) -> tuple[list[Job], str | None]:
        """A page of jobs (of `tenant`, when given) in submission order and the cursor of the
        next page (None: last)."""
        if not 1 <= limit <= MAX_PAGE:
            raise InvalidQueryError(f"`limit` must be in [1, {MAX_PAGE}], got {limit}")
        after = _decode(cursor)
        q = (
            sa.select(_jobs)
            .where(_jobs.c.seq > after, *_of(tenant))
            .order_by(_jobs.c.seq)
            .limit(limit + 1)
        )
        if state is not None:
            q = q.where(_jobs.c.state == JobState(state).value)
        with self.engine.connect() as c:
            rows = c.execute(q).mappings().all()
        page = rows[:limit]
        more = len(rows) > limit
        return [_snapshot(r) for r in page], (_encode(page[-1]["seq"]) if more else None)


def _fence(attempt: int | None) -> list[Any]:
    """The condition that the claim numbered `attempt` still holds a job (none: no fence)."""
    return [] if attempt is None else [_jobs.c.attempts == attempt]


#: The states of a job that has not ended.
UNFINISHED = (JobState.queued.value, JobState.running.value)


def _of(tenant: str | None) -> list[Any]:
    """The condition that a job is `tenant`'s (none: any tenant's)."""
    return [] if tenant is None else [_jobs.c.tenant == tenant]


def _scoped(tenant: str, key: str) -> str:
    """The stored form of `tenant`'s idempotency `key`: unique across tenants (a header
    value never holds a newline), and the key alone for the default tenant, as before."""
    return key if tenant == DEFAULT_TENANT else f"{tenant}\n{key}"


#: Columns later versions gave the jobs table: name, SQL type and clause, index or not.
_ADDED = (
    ("reuse_key", "VARCHAR(64)", True),
    ("tenant", f"VARCHAR(64) NOT NULL DEFAULT '{DEFAULT_TENANT}'", True),
)


def _migrate(engine: sa.Engine) -> None:
    """Add the columns later versions gave the jobs table to a table made before them (the
    jobs stored before tenants are the default tenant's), and widen the idempotency key."""
    table = _jobs.name
    for name, kind, indexed in _ADDED:
        if name in {c["name"] for c in sa.inspect(engine).get_columns(table)}:
            continue
        try:
            with engine.begin() as c:
                c.execute(sa.text(f"ALTER TABLE {table} ADD COLUMN {name} {kind}"))
                if indexed:
                    c.execute(sa.text(f"CREATE INDEX ix_{table}_{name} ON {table} ({name})"))
        except sa.exc.DBAPIError:  # another process sharing the store added it first
            if name not in {c["name"] for c in sa.inspect(engine).get_columns(table)}:
                raise
    if engine.dialect.name == "postgresql":  # SQLite does not enforce a VARCHAR's length
        key = next(
            c for c in sa.inspect(engine).get_columns(table) if c["name"] == "idempotency_key"
        )
        if getattr(key["type"], "length", None) != 300:
            with engine.begin() as c:
                c.execute(
                    sa.text(f"ALTER TABLE {table} ALTER COLUMN idempotency_key TYPE VARCHAR(300)")
                )


def _encode(seq: int) -> str:
    return f"s{seq}"


#: A cursor this store hands out: ``s`` and a row number that fits a 64-bit integer.
_CURSOR = re.compile(r"s([0-9]{1,18})")
#: A job id this store hands out (`secrets.token_urlsafe`), within the column's width.
_JOB_ID = re.compile(r"[A-Za-z0-9_-]{1,32}")


def _decode(cursor: str | None) -> int:
    if cursor is None:
        return 0
    found = _CURSOR.fullmatch(cursor)
    if found is None:
        raise InvalidQueryError(f"`cursor` {cursor!r} is not one this service returned")
    return int(found.group(1))


def _unscoped(stored: str | None) -> str | None:
    """The client's idempotency key of its stored form (`_scoped`)."""
    return None if stored is None else stored.rpartition("\n")[2]


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)  # SQLite drops the zone


def _snapshot(row: Any) -> Job:
    return Job(
        id=row["id"],
        tenant=row["tenant"],
        state=JobState(row["state"]),
        request=json.loads(row["request"]),
        idempotency_key=_unscoped(row["idempotency_key"]),
        evaluations=int(row["evaluations"]),
        best=row["best"],
        result=None if row["result"] is None else json.loads(row["result"]),
        error=row["error"],
        cancel_requested=bool(row["cancel_requested"]),
        attempts=int(row["attempts"]),
        created_at=_aware(row["created_at"]),
        updated_at=_aware(row["updated_at"]),
    )
