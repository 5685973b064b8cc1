"""Shared fixtures and scenario builders."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from solver import Scenario

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def references() -> dict[str, Any]:
    """Reference values with their sources (tests/data/references.json)."""
    return json.loads((DATA / "references.json").read_text())


@pytest.fixture(autouse=True)
def _job_store_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Services built by tests keep their job store in a temporary folder, never in the tree."""
    monkeypatch.setenv("DVATUNE_DATABASE_URL", f"sqlite:///{tmp_path / 'jobs.db'}")
    monkeypatch.delenv("DVATUNE_API_TOKEN", raising=False)


def example(name: str) -> Scenario:
    """A scenario from examples/."""
    return Scenario.model_validate_json((ROOT / "examples" / f"{name}.json").read_text())
