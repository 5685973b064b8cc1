"""Service settings, read from ``DVATUNE_*`` environment variables."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from service.api.tenants import DEFAULT, Tenant, digest, read_tokens


class Settings(BaseSettings):
    """Limits and resources of one service instance."""

    model_config = SettingsConfigDict(env_prefix="DVATUNE_", frozen=True)

    database_url: str = Field("sqlite:///dvatune.db", description="Job store (SQLAlchemy URL).")
    workers: int = Field(2, ge=1, le=64, description="Solver processes for synchronous calls.")
    job_workers: int = Field(1, ge=0, le=64, description="Job worker processes.")
    job_lease: float = Field(
        30.0,
        ge=1.0,
        le=3600.0,
        description="Seconds without a heartbeat after which a running job is run again, s.",
    )
    max_simulate_time: float = Field(
        20.0, gt=0.0, description="Longest time integration of POST /v1/simulate, s."
    )
    sync_grace: float = Field(
        5.0,
        gt=0.0,
        le=600.0,
        description="Seconds a synchronous call may run past its time limit (`time_limit` of "
        "POST /v1/optimize, `max_simulate_time` of POST /v1/simulate), its wait for a solver "
        "process included; then it is stopped and answered 504.",
    )
    store_timeout: float = Field(
        20.0,
        gt=0.0,
        le=600.0,
        description="Seconds a request waits for the job store (a statement is bounded at "
        "15 s by the database; a store that stalls answers nothing); then a 503.",
    )
    max_pending: int = Field(
        8,
        ge=0,
        le=10_000,
        description="Synchronous calls that may wait for a solver process; past them a 503.",
    )
    max_series_values: int = Field(
        1_000_000,
        ge=1_000,
        description="Largest series of POST /v1/simulate: samples x (time, midspan and six "
        "quantities per subsystem); about 20 bytes each in the response.",
    )
    max_streamed_values: int = Field(
        10_000_000,
        ge=1_000,
        description="Largest series of POST /v1/simulate/series (CSV, streamed from a file "
        "of about 22 bytes a value).",
    )
    max_body_bytes: int = Field(1_000_000, ge=1_000, description="Largest request body, bytes.")
    max_sync_time_limit: float = Field(
        10.0, gt=0.0, description="Largest `time_limit` of POST /v1/optimize, s."
    )
    api_token: str | None = Field(
        None,
        description="Bearer token every endpoint but /livez and /health needs: the tenant "
        "`default`.",
    )
    api_tokens: Path | None = Field(
        None,
        description="File of `<tenant> <sha256 hex of its token> [limit=value ...]` lines: "
        "several tokens, each a tenant that sees and cancels only its own jobs "
        "(`service.api.tenants`).",
    )
    max_queued_jobs: int | None = Field(
        100, ge=1, description="Jobs a tenant may have queued or running; past them a 429."
    )
    max_job_time_limit: float | None = Field(
        None, gt=0.0, description="Largest `time_limit` of a tenant's job, s (None: 24 h)."
    )
    max_job_evaluations: int | None = Field(
        None, ge=1, description="Largest `max_evaluations` of a tenant's job (None: no limit)."
    )

    def open_tenant(self) -> Tenant:
        """The tenant `default` with this service's limits: the single `api_token`'s, and
        every request's when the service has no token."""
        return Tenant(
            DEFAULT, self.max_queued_jobs, self.max_job_time_limit, self.max_job_evaluations
        )

    def tokens(self) -> dict[str, Tenant] | None:
        """The tenants by token digest (`api_tokens` and `api_token`); None: no token, an
        open service. Raises `TokensFileError` for a file it cannot use."""
        if self.api_token is None and self.api_tokens is None:
            return None
        out = {} if self.api_tokens is None else read_tokens(self.api_tokens, self.open_tenant())
        if self.api_token is not None:
            out[digest(self.api_token)] = self.open_tenant()
        return out
