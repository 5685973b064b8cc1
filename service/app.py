"""``uvicorn service.app:app`` serves the dvatune HTTP API (`service.api.factory.create_app`)."""

from __future__ import annotations

from service.api.factory import create_app

app = create_app()
