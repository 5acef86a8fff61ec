"""Benchmark output: a readable table for people, then one JSON line for scripts."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from src.utils.io import atomic_path


def _cell(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return f"{value:.4g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A Markdown table of ``rows`` restricted to ``columns`` (missing cells are blank)."""
    cells = [[_cell(row.get(c, "")) for c in columns] for row in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(columns)]
    header = "| " + " | ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)) + " |"
    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = [
        "| " + " | ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) + " |" for r in cells
    ]
    return "\n".join([header, rule, *body])


def emit_report(
    summary: Mapping[str, Any],
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    out: Path | None = None,
) -> None:
    """Print the table, then ``summary`` as one JSON object on the last line; with
    ``out``, also write ``summary`` there (indented), atomically."""
    print(format_table(rows, columns), flush=True)
    print(json.dumps(summary, sort_keys=False), flush=True)
    if out is not None:
        with atomic_path(out, suffix=".json") as tmp:
            tmp.write_text(json.dumps(summary, indent=4) + "\n")
