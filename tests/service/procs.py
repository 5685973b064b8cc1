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
