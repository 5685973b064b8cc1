"""Plain-text output for the terminal."""

from __future__ import annotations

from collections.abc import Sequence

from solver.models import unit_of


def table(rows: Sequence[Sequence[str]]) -> str:
    """`rows` (the first one a header) as left-aligned columns two spaces apart."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows)


#: SI unit of a reported quantity.
unit = unit_of
