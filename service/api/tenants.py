"""Tenants: who a bearer token belongs to, and the limits on that tenant's jobs.

`DVATUNE_API_TOKENS` names a file of lines ``<tenant> <sha256 hex of the token>``, each
optionally followed by limits that replace the service's defaults for that tenant:
``max_queued_jobs=N``, ``max_job_time_limit=S`` (seconds), ``max_job_evaluations=N``.
Blank lines and ``#`` comments are skipped. No token is stored in clear: the file holds
digests, and a request's token is hashed and looked up. ``DVATUNE_API_TOKEN`` (one token)
is the tenant `DEFAULT`; so is every request of a service without tokens, and every job
stored before tenants existed.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, replace
from pathlib import Path

from service.jobs.store import DEFAULT_TENANT

#: The tenant of the single `DVATUNE_API_TOKEN`, of a service without tokens, and of jobs
#: stored before tenants.
DEFAULT = DEFAULT_TENANT
#: A tenant's name.
NAME = re.compile(r"[A-Za-z0-9_.-]{1,64}")
#: A token's digest as the file holds it.
DIGEST = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class Tenant:
    """A tenant and the limits on its jobs (None: no limit)."""

    name: str
    max_queued_jobs: int | None
    max_job_time_limit: float | None
    max_job_evaluations: int | None


class TokensFileError(ValueError):
    """A tokens file the service cannot use (the message names the file and the line)."""


def digest(token: str) -> str:
    """The sha256 hex digest of `token`, as a tokens file holds it."""
    return hashlib.sha256(token.encode()).hexdigest()


def read_tokens(path: Path, defaults: Tenant) -> dict[str, Tenant]:
    """The tenants of the tokens file at `path`, by token digest; limits not given in a
    line are `defaults`'. Raises `TokensFileError` naming the line of any mistake."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TokensFileError(f"DVATUNE_API_TOKENS: cannot read {path}: {exc}") from exc
    tenants: dict[str, Tenant] = {}
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        where = f"DVATUNE_API_TOKENS: {path}, line {number}"
        if len(words) < 2 or not NAME.fullmatch(words[0]) or not DIGEST.fullmatch(words[1]):
            raise TokensFileError(
                f"{where}: expected `<tenant> <sha256 hex of its token> [limit=value ...]`, "
                "the tenant of letters, digits, `_.-` (at most 64)"
            )
        if words[1] in tenants:
            raise TokensFileError(f"{where}: this token's digest is listed twice")
        tenants[words[1]] = _limited(replace(defaults, name=words[0]), words[2:], where)
    return tenants


def _limited(tenant: Tenant, words: list[str], where: str) -> Tenant:
    """`tenant` with the limits `words` (``name=value``) in place of its own."""
    kinds = {"max_queued_jobs": int, "max_job_time_limit": float, "max_job_evaluations": int}
    for word in words:
        key, _, value = word.partition("=")
        if key not in kinds:
            raise TokensFileError(f"{where}: unknown limit {key!r}; known: {', '.join(kinds)}")
        try:
            number = kinds[key](value)
        except ValueError:
            raise TokensFileError(f"{where}: `{key}` must be a number, got {value!r}") from None
        if not number > 0:
            raise TokensFileError(f"{where}: `{key}` must be positive, got {value}")
        tenant = replace(tenant, **{key: number})
    return tenant
