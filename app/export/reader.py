"""Re-import an export directory: every table, values decoded (app.evaluation.from_tables
rebuilds evaluation traces from them)."""

from __future__ import annotations

import csv
import json
from datetime import datetime
from pathlib import Path
from typing import Any

from app.export import csvsafe
from app.export.writers import MANIFEST

_BOOL = {"true": True, "false": False}


def _cast(value: str, kind: str) -> Any:
    """CSV text back to the column's kind (the manifest's column_kinds); empty is None."""
    if value == "":
        return None
    if kind == "bool":
        return _BOOL[value]
    if kind == "int":
        return int(value)
    if kind == "float":
        return float(value)
    if kind == "datetime":
        return datetime.fromisoformat(value)
    return value


def _read_table(path: Path, fmt: str, json_cols: list[str], kinds: dict[str, str]
                ) -> list[dict[str, Any]]:
    times = [c for c, kind in kinds.items() if kind == "datetime"]
    if fmt == "jsonl":
        rows = [json.loads(line) for line in path.read_text().splitlines() if line]
        for row in rows:
            row.update({c: datetime.fromisoformat(row[c]) for c in times if row.get(c)})
        return rows
    if fmt == "parquet":
        # deferred: loads pyarrow
        import pyarrow.parquet as pq

        rows = pq.read_table(path).to_pylist()
    else:
        with path.open(newline="") as fh:
            rows = [{k: _cast(csvsafe.restore(v), kinds.get(k, "str")) for k, v in r.items()}
                    for r in csv.DictReader(fh)]
    for row in rows:
        for c in json_cols:
            if isinstance(row.get(c), str):
                row[c] = json.loads(row[c])
    return rows


def read_export(directory: Path) -> dict[str, list[dict[str, Any]]]:
    """Every table of an export written by `write_export`, values decoded."""
    manifest = json.loads((directory / MANIFEST).read_text())
    fmt = manifest["format"]
    kinds = manifest.get("column_kinds", {})
    return {
        name: _read_table(directory / f"{name}.{fmt}", fmt, manifest["json_columns"].get(name, []),
                          kinds.get(name, {}))
        for name in manifest["tables"]
    }
