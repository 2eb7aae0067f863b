"""Write export tables as CSV, Parquet (pyarrow) or JSON Lines, with a manifest and dictionary."""

from __future__ import annotations

import csv
import io
import json
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from app.export import dictionary
from app.export.tables import TABLES

FORMATS = ("csv", "parquet", "jsonl")
MANIFEST = "manifest.json"


def _flat(row: dict[str, Any], json_cols: list[str]) -> dict[str, Any]:
    """JSON columns as JSON text (flat formats)."""
    return {k: (json.dumps(v) if k in json_cols and v is not None else v) for k, v in row.items()}


def write_csv(path: Path, columns: list[str], rows: list[dict], json_cols: list[str]) -> None:
    """CSV with a header; booleans as true/false, missing as empty."""
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            flat = _flat(row, json_cols)
            writer.writerow({k: ("true" if v is True else "false" if v is False else v)
                             for k, v in flat.items()})


def write_parquet(path: Path, columns: list[str], rows: list[dict], json_cols: list[str]) -> None:
    """Parquet via pyarrow; JSON columns as strings, an all-empty column typed as string."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    flat = [_flat(r, json_cols) for r in rows]  # once per row, not once per row and column
    arrays = {}
    for c in columns:
        values = [f[c] for f in flat]
        if all(v is None for v in values):
            arrays[c] = pa.array(values, type=pa.string())
        elif any(isinstance(v, float) for v in values):
            arrays[c] = pa.array([None if v is None else float(v) for v in values])
        else:
            arrays[c] = pa.array(values)
    pq.write_table(pa.table(arrays) if columns else pa.table({}), path)


def write_jsonl(path: Path, columns: list[str], rows: list[dict], json_cols: list[str]) -> None:
    """One JSON object per line, JSON columns kept as nested values."""
    with path.open("w") as fh:
        for row in rows:
            fh.write(json.dumps({c: row.get(c) for c in columns}) + "\n")


_WRITERS = {"csv": write_csv, "parquet": write_parquet, "jsonl": write_jsonl}


def write_export(tables: dict[str, list[dict]], out: Path, fmt: str, study_id: str,
                 exclude_excluded: bool) -> Path:
    """Write every table plus data-dictionary.md and manifest.json into `out`."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; valid: {', '.join(FORMATS)}")
    out.mkdir(parents=True, exist_ok=True)
    json_cols = dictionary.json_columns()
    for name, rows in tables.items():
        columns = [c.name for c in TABLES[name][0]]
        _WRITERS[fmt](out / f"{name}.{fmt}", columns, rows, json_cols[name])
    (out / "data-dictionary.md").write_text(dictionary.markdown())
    manifest = {
        "study_id": study_id, "format": fmt, "exclude_excluded": exclude_excluded,
        "created_at": datetime.now(UTC).isoformat(), "json_columns": json_cols,
        "column_kinds": dictionary.column_kinds(),
        "tables": {name: len(rows) for name, rows in tables.items()},
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return out


def zip_directory(directory: Path) -> bytes:
    """The export directory as a zip archive (dashboard download)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(directory.iterdir()):
            zf.write(path, path.name)
    return buffer.getvalue()
