"""``/health``: is the service up."""

from __future__ import annotations

from fastapi import APIRouter

from service.api.schemas import Health

router = APIRouter(tags=["service"])


@router.get("/health", operation_id="health")
async def health() -> Health:
    """Liveness: answers at once, whatever the workers are doing."""
    return Health()
