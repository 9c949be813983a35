"""Write evaluation results: one JSON file and one Markdown table per evaluation."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from slr_warp.evaluation.metrics import to_jsonable

__all__ = ["range_label", "rename_columns", "write_report"]


def range_label(limit: float) -> str:
    """``"[-1, 1]"`` for a symmetric command range of half-width ``limit``."""
    return f"[-{limit:g}, {limit:g}]"


def rename_columns(table: str, names: dict[str, str]) -> str:
    """``table`` (Markdown) with the header cells in ``names`` renamed (other lines unchanged)."""
    header, _, rest = table.partition("\n")
    cells = [cell.strip() for cell in header.strip().strip("|").split("|")]
    return "| " + " | ".join(names.get(cell, cell) for cell in cells) + " |\n" + rest


def write_report(out_dir: str | Path, name: str, data: dict[str, Any], table: str,
                 title: str | None = None) -> dict[str, Path]:
    """Write ``<name>.json`` (``data``, NaN as null) and ``<name>.md`` (``table``) into ``out_dir``.

    Returns ``{"json": path, "markdown": path}``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / f"{name}.json", "markdown": out_dir / f"{name}.md"}
    paths["json"].write_text(json.dumps(to_jsonable(data), indent=2) + "\n")
    heading = f"# {title}\n\n" if title else ""
    paths["markdown"].write_text(heading + table)
    return paths
