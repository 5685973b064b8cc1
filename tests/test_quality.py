"""The repository's own checks: lint, format, types, and the README's commands."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT


def _tool(name: str) -> list[str]:
    exe = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if exe is None:
        pytest.fail(f"{name} is not installed; install the test extra: pip install -e '.[test]'")
    return [exe]


@pytest.mark.parametrize(
    "args",
    [["ruff", "check", "."], ["ruff", "format", "--check", "."], ["mypy"]],
    ids=["ruff-check", "ruff-format", "mypy"],
)
def test_tool_clean(args: list[str]) -> None:
    cmd = [*_tool(args[0]), *args[1:]]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ci_runs_the_readme_test_command() -> None:
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci in readme


def test_python_version() -> None:
    assert sys.version_info >= (3, 11)


def test_readme_points_only_to_files_in_the_repository() -> None:
    import re

    readme = (ROOT / "README.md").read_text()
    paths = set(
        re.findall(r"`((?:docs|examples|bench|tests|solver|optim|service)/[\w./-]+)`", readme)
    )
    paths |= set(re.findall(r"((?:examples|bench|docs)/[\w-]+\.(?:json|py|md))", readme))
    assert paths and "docs/physics.md" in paths
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, missing
    assert "DESIGN.md" not in readme
