"""The OpenAPI document as it should read (`python -m service.openapi` commits it)."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from service.api.schemas import Problem


def document(app: FastAPI) -> dict[str, Any]:
    """The app's OpenAPI document: the `Problem` schema among the components, and no error
    response but those each route declares (FastAPI adds a 422 of its own shape to every
    route with parameters; ours are problem+json)."""
    if app.openapi_schema is not None:
        return app.openapi_schema
    spec = get_openapi(title=app.title, version=app.version, summary=app.summary, routes=app.routes)
    auto = {"$ref": "#/components/schemas/HTTPValidationError"}
    for ops in spec["paths"].values():
        for op in ops.values():
            op["responses"] = {
                code: r
                for code, r in op["responses"].items()
                if r.get("content", {}).get("application/json", {}).get("schema") != auto
            }
    schemas = spec.setdefault("components", {}).setdefault("schemas", {})
    for unused in ("HTTPValidationError", "ValidationError"):
        schemas.pop(unused, None)
    schemas[Problem.__name__] = Problem.model_json_schema(
        ref_template="#/components/schemas/{model}"
    )
    app.openapi_schema = spec
    return spec
