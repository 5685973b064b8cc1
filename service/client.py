"""Typed Python client of the dvatune HTTP API.

Exceptions::

    DvatuneError                 base class
    ├── TransportError           no answer (connection refused, timeout) after the retries
    ├── JobError                 `Client.wait`: the job ended without success; `.job` holds
    │   │                        it, with the best design found in `.job.result` when any
    │   ├── JobFailedError       state failed (`.job.error` says why)
    │   └── JobCancelledError    state cancelled
    └── APIError                 the service answered with a problem document
        ├── InvalidRequestError  422: `.errors` lists every bad field as {loc, msg}
        ├── UnauthorizedError    401
        └── ServerError          5xx

Every `APIError` carries the `request`, the `response` and the parsed `problem`. The bearer
token defaults to the environment's ``DVATUNE_API_TOKEN``, as the service reads it.
Idempotent calls (simulate, optimize, the job reads, cancel, and submit with an idempotency
key) are retried on connection errors and 503 with exponential backoff.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, TypeVar

import httpx
from pydantic import BaseModel

from optim import DesignProblem, DesignResult
from service.api.schemas import JobPage, JobView
from service.jobs.state import JobState
from solver import Scenario, SimulationResult

M = TypeVar("M", bound=BaseModel)


#: Longest wait (s) a ``Retry-After`` may ask of the client between two tries.
MAX_RETRY_AFTER = 30.0


def _retry_after(r: httpx.Response) -> float:
    """The seconds ``Retry-After`` asks for (0 when absent or a date)."""
    try:
        return min(MAX_RETRY_AFTER, max(0.0, float(r.headers.get("Retry-After", 0))))
    except ValueError:
        return 0.0


class DvatuneError(Exception):
    """Base class of the client's errors."""


class TransportError(DvatuneError):
    """The service could not be reached."""


class JobError(DvatuneError):
    """A job ended without success; `job` is its last view (partial result included)."""

    def __init__(self, job: JobView) -> None:
        self.job = job
        why = f": {job.error}" if job.error else ""
        super().__init__(f"job {job.id} {job.state.value}{why}")


class JobFailedError(JobError):
    """The job failed."""


class JobCancelledError(JobError):
    """The job was cancelled; `job.result` holds the best design found before, if any."""


class APIError(DvatuneError):
    """The service answered with an error (a problem document)."""

    def __init__(self, request: httpx.Request, response: httpx.Response) -> None:
        try:
            self.problem: dict[str, Any] = response.json()
        except ValueError:
            self.problem = {"title": response.reason_phrase, "detail": response.text}
        self.request, self.response = request, response
        self.status = response.status_code
        detail = self.problem.get("detail") or self.problem.get("title") or ""
        super().__init__(f"{self.status} {request.method} {request.url.path}: {detail}")


class InvalidRequestError(APIError):
    """422: the request named in `errors` was invalid."""

    @property
    def errors(self) -> list[dict[str, Any]]:
        """Every bad field as ``{loc, msg}``."""
        return list(self.problem.get("errors") or [])


class UnauthorizedError(APIError):
    """401: missing or wrong bearer token."""


class ServerError(APIError):
    """5xx."""


def _error(request: httpx.Request, response: httpx.Response) -> APIError:
    if response.status_code == 422:
        return InvalidRequestError(request, response)
    if response.status_code == 401:
        return UnauthorizedError(request, response)
    if response.status_code >= 500:
        return ServerError(request, response)
    return APIError(request, response)


class Client:
    """Client of one dvatune service.

    Parameters
    ----------
    base_url : str
        The service root, e.g. ``http://127.0.0.1:8000``.
    token : str, optional
        Bearer token when the service requires one (default: the environment's
        ``DVATUNE_API_TOKEN``; pass ``""`` for none).
    timeout : float
        Per-request timeout, s.
    retries : int
        Extra attempts of idempotent calls on connection errors and 503.
    http_client : httpx.Client, optional
        An ``httpx.Client`` to use instead of a new one (tests pass the app's).
    """

    def __init__(
        self,
        base_url: str,
        *,
        token: str | None = None,
        timeout: float = 120.0,
        retries: int = 3,
        http_client: httpx.Client | None = None,
    ) -> None:
        if token is None:
            token = os.environ.get("DVATUNE_API_TOKEN")
        self._auth = {"authorization": f"Bearer {token}"} if token else {}
        self._own = http_client is None
        self._http = http_client or httpx.Client(base_url=base_url, timeout=timeout)
        self._retries = retries

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection pool (not a client passed in)."""
        if self._own:
            self._http.close()

    def health(self) -> bool:
        """Whether the service is ready (``/health``: its store, solver pool and job workers
        answer); False when it says it is not (503)."""
        try:
            r = self._call("GET", "/health", None, {}, retry=False)
        except APIError as exc:
            if exc.status == 503:
                return False
            raise
        return bool(r.json().get("status") == "ok")

    def simulate(self, scenario: Scenario, *, samples: int = 0) -> SimulationResult:
        """`solver.simulate` on the service."""
        body = scenario.model_dump(mode="json")
        r = self._call("POST", "/v1/simulate", body, {"samples": samples})
        return SimulationResult.model_validate(r.json())

    def series(self, scenario: Scenario, samples: int, into: str | Path) -> Path:
        """The histories of `scenario` at `samples` evenly spaced times, as the CSV of ``POST
        /v1/simulate/series`` written to the file `into` as it arrives (any length within the
        service's cap, at constant memory); its path. ``numpy.loadtxt(path, delimiter=",",
        skiprows=1)`` reads it back."""
        body = scenario.model_dump(mode="json")
        out = Path(into)
        self._call("POST", "/v1/simulate/series", body, {"samples": samples}, into=out)
        return out

    def optimize(self, problem: DesignProblem) -> DesignResult:
        """`optim.optimize` on the service (short budgets; longer ones are jobs)."""
        r = self._call("POST", "/v1/optimize", problem.model_dump(mode="json"), {})
        return DesignResult.model_validate(r.json())

    def submit(self, problem: DesignProblem, *, idempotency_key: str | None = None) -> JobView:
        """Queue an optimisation job (retried safely when an idempotency key is given)."""
        headers = {"idempotency-key": idempotency_key} if idempotency_key else {}
        r = self._call(
            "POST",
            "/v1/jobs",
            problem.model_dump(mode="json"),
            {},
            headers=headers,
            retry=idempotency_key is not None,
        )
        return JobView.model_validate(r.json())

    def job(self, job_id: str) -> JobView:
        """The job's current state, progress, result or error."""
        return JobView.model_validate(self._call("GET", f"/v1/jobs/{job_id}", None, {}).json())

    def jobs(
        self, *, state: str | None = None, limit: int = 50, cursor: str | None = None
    ) -> JobPage:
        """One page of jobs in submission order."""
        params: dict[str, Any] = {"limit": limit}
        params |= {"state": state} if state else {}
        params |= {"cursor": cursor} if cursor else {}
        return JobPage.model_validate(self._call("GET", "/v1/jobs", None, params).json())

    def cancel(self, job_id: str) -> JobView:
        """Cancel a queued or running job."""
        return JobView.model_validate(self._call("DELETE", f"/v1/jobs/{job_id}", None, {}).json())

    def wait(self, job_id: str, *, timeout: float = 600.0, poll: float = 0.2) -> JobView:
        """Poll the job with growing intervals (at most 5 s) until it succeeds.

        Raises
        ------
        JobFailedError, JobCancelledError
            The job ended otherwise; the error's `job` carries its partial result.
        TimeoutError
            The job is still queued or running after `timeout` seconds.
        """
        deadline = time.monotonic() + timeout
        while True:
            job = self.job(job_id)
            if job.state is JobState.succeeded:
                return job
            if job.state is JobState.failed:
                raise JobFailedError(job)
            if job.state is JobState.cancelled:
                raise JobCancelledError(job)
            if time.monotonic() >= deadline:
                raise TimeoutError(f"job {job_id} still {job.state.value} after {timeout} s")
            time.sleep(min(poll, max(0.0, deadline - time.monotonic())))
            poll = min(2 * poll, 5.0)

    def _call(
        self,
        method: str,
        path: str,
        body: Any,
        params: dict[str, Any],
        *,
        headers: dict[str, str] | None = None,
        retry: bool = True,
        into: Path | None = None,
    ) -> httpx.Response:
        """`method` `path`, retried on transport errors and 503s; with `into`, a successful
        answer's body is streamed into that file instead of read."""
        delay = 0.2
        attempts = self._retries + 1 if retry else 1
        for attempt in range(attempts):
            last = attempt == attempts - 1
            try:
                request = self._http.build_request(
                    method,
                    path,
                    json=body,
                    params=params,
                    headers={**self._auth, **(headers or {})},
                )
                r = self._http.send(request, stream=into is not None)
                if into is not None:
                    try:
                        if r.is_success:
                            with into.open("wb") as f:
                                for chunk in r.iter_bytes():
                                    f.write(chunk)
                        else:
                            r.read()
                    finally:
                        r.close()
            except httpx.TransportError as exc:
                if last:
                    raise TransportError(f"{method} {path}: {exc}") from exc
            else:
                if r.status_code == 503 and not last:  # busy: wait as long as it asks
                    delay = max(delay, _retry_after(r))
                elif r.is_error:
                    raise _error(r.request, r)
                else:
                    return r
            time.sleep(delay)
            delay *= 2
        raise AssertionError("unreachable")
