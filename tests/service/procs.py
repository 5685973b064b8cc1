"""Process helpers of the reliability tests (Linux /proc)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path


def _stats() -> Iterator[tuple[int, list[str]]]:
    """(pid, fields of /proc/pid/stat after the command name) of every live process."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                yield int(entry.name), fields


def children(pid: int) -> list[int]:
    """Pids of the live processes whose parent is `pid`."""
    return [p for p, f in _stats() if int(f[1]) == pid]


def session(sid: int) -> list[int]:
    """Pids of the live processes of session `sid`."""
    return [p for p, f in _stats() if int(f[3]) == sid]


def alive(pid: int) -> bool:
    """Whether process `pid` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


#: Modules a light entry point must not load: the solver's kernels, the optimisers, plots,
#: the web app.
HEAVY = ("numba", "casadi", "cvxpy", "optuna", "matplotlib", "fastapi", "service.api.factory")


def heavy_modules_after(statements: str) -> list[str]:
    """The `HEAVY` modules a fresh interpreter has loaded after running `statements`."""
    import subprocess
    import sys

    code = f"{statements}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    return out.splitlines()[-1].split()
