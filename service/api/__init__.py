"""The dvatune HTTP API (FastAPI): `service.api.factory.create_app` builds it;
``uvicorn service.app:app`` serves it.

Solver and optimiser work runs in a process pool, never on the event loop; jobs live in the
job store and run in its worker processes. Every error is an RFC 9457 problem document
(`errors`). One router per resource (`routes`), the dependencies in `deps`, the API's own
schemas in `schemas` (all the Python client imports).
"""
