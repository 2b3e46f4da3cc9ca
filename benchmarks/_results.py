"""Writing a benchmark's rows: ``NAME.json`` (command, date, rows) and ``NAME.md`` (the same as a table)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def write_rows(
    out: str | Path,
    name: str,
    command: str,
    rows: Sequence[dict[str, Any]],
    *,
    cols: Sequence[str] | None = None,
    cell: Callable[[Any], str] = str,
    notes: str = "",
) -> dict[str, Any]:
    """Write ``rows`` under ``out`` as ``name.json`` and ``name.md`` (columns ``cols``, every key of the
    first row by default, each value through ``cell``; ``notes`` under the table), print the table, and
    return what the JSON holds."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = {"command": command, "date": time.strftime("%Y-%m-%d %H:%M:%S"), "rows": list(rows)}
    (out / f"{name}.json").write_text(json.dumps(result, indent=1))
    cols = list(rows[0]) if cols is None else list(cols)
    lines = [
        f"Command: `{command}` ({result['date']})",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    lines += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for r in rows]
    if notes:
        lines += ["", notes]
    (out / f"{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return result
