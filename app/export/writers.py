"""Write export tables as CSV, Parquet (pyarrow) or JSON Lines, with a manifest and dictionary.

Writers consume rows as they come (Parquet: in row groups of `BATCH`), so memory is bounded by
a batch of rows, not a table.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from datetime import UTC, datetime
from itertools import islice
from pathlib import Path
from typing import Any

from app.export import csvsafe, dictionary, folder
from app.export.tables import columns, describe
from app.files import private_file

FORMATS = ("csv", "parquet", "jsonl")
MANIFEST = folder.MANIFEST


def _text(value: Any) -> Any:
    """A value for a text format: aware datetimes as ISO 8601 with their offset."""
    return value.isoformat() if isinstance(value, datetime) else value


def _flat(row: dict[str, Any], json_cols: list[str]) -> dict[str, Any]:
    """JSON columns as JSON text (flat formats)."""
    return {k: (json.dumps(v) if k in json_cols and v is not None else v) for k, v in row.items()}


Progress = Callable[[str, int], None]  # (table, rows written so far)
BATCH = 500  # rows per Parquet row group and per progress report


def _batches(rows: Iterable[dict]) -> Iterator[list[dict]]:
    it = iter(rows)
    while batch := list(islice(it, BATCH)):
        yield batch


def _counted(rows: Iterable[dict], table: str, progress: Progress | None) -> Iterator[dict]:
    """`rows`, reporting the count to `progress` every `BATCH` rows."""
    count = 0
    for count, row in enumerate(rows, 1):  # noqa: B007 (count is read after the loop)
        yield row
        if progress and count % BATCH == 0:
            progress(table, count)
    if progress:
        progress(table, count)


def write_csv(path: Path, columns: list[str], rows: Iterable[dict], json_cols: list[str],
              kinds: dict[str, str] | None = None, progress: Progress | None = None) -> int:
    """CSV with a header; booleans as true/false, missing as empty, text neutralised against
    spreadsheet formulas (app.export.csvsafe). Returns the row count."""
    count = 0
    with path.open("w", newline="") as fh:
        writer = csvsafe.dict_writer(fh, columns)
        writer.writeheader()
        for row in _counted(rows, path.stem, progress):
            writer.writerow({k: ("true" if v is True else "false" if v is False else _text(v))
                             for k, v in _flat(row, json_cols).items()})
            count += 1
    return count


def _arrow_type(kind: str):  # noqa: ANN202
    """The Parquet column type of a column kind (JSON as text, times as UTC timestamps)."""
    # deferred: loads pyarrow
    import pyarrow as pa

    if kind == "datetime":
        return pa.timestamp("us", tz="UTC")
    return {"int": pa.int64, "float": pa.float64, "bool": pa.bool_}.get(kind, pa.string)()


def write_parquet(path: Path, columns: list[str], rows: Iterable[dict], json_cols: list[str],
                  kinds: dict[str, str] | None = None, progress: Progress | None = None) -> int:
    """Parquet via pyarrow, one row group per batch; types from the column kinds (JSON as text)."""
    # deferred: loads pyarrow
    import pyarrow as pa
    import pyarrow.parquet as pq

    kinds = kinds or {}
    schema = pa.schema([(c, _arrow_type(kinds.get(c, "str"))) for c in columns])
    count = 0
    with pq.ParquetWriter(path, schema) as writer:
        for batch in _batches(rows):
            flat = [_flat(r, json_cols) for r in batch]  # once per row, not per row and column
            writer.write_table(pa.table(
                {c: pa.array([f[c] for f in flat], type=schema.field(c).type) for c in columns},
                schema=schema))
            count += len(batch)
            if progress:
                progress(path.stem, count)
    return count


def write_jsonl(path: Path, columns: list[str], rows: Iterable[dict], json_cols: list[str],
                kinds: dict[str, str] | None = None, progress: Progress | None = None) -> int:
    """One JSON object per line, JSON columns kept as nested values."""
    count = 0
    with path.open("w") as fh:
        for row in _counted(rows, path.stem, progress):
            fh.write(json.dumps({c: _text(row.get(c)) for c in columns}) + "\n")
            count += 1
    return count


_WRITERS = {"csv": write_csv, "parquet": write_parquet, "jsonl": write_jsonl}


def write_export(tables: Mapping[str, Iterable[dict]] | Iterable[tuple[str, Iterable[dict]]],
                 out: Path, fmt: str, study_id: str, exclude_excluded: bool,
                 progress: Progress | None = None, extra: Callable[[Path], list[str]] | None = None,
                 **options: Any) -> dict[str, int]:
    """Write every table (streamed, one batch in memory) plus the dictionary and manifest.

    `tables` is a mapping or the (name, rows) pairs of `tables.stream`; returns rows per table.
    `options` (e.g. derived="final") are recorded in the manifest; `extra` writes more files
    into the folder and names them (the manifest lists them). `out` must be new, empty or an
    earlier export's folder (`folder.staged`): the export appears there whole or not at all.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; valid: {', '.join(FORMATS)}")
    with folder.staged(Path(out)) as work:
        counts = _write_all(tables, work, fmt, study_id, exclude_excluded, progress, options)
        if extra is not None:
            manifest = json.loads((work / MANIFEST).read_text())
            manifest["files"] = sorted([*manifest["files"], *extra(work)])
            (work / MANIFEST).write_text(json.dumps(manifest, indent=1))
        return counts


def _write_all(tables: Mapping[str, Iterable[dict]] | Iterable[tuple[str, Iterable[dict]]],
               out: Path, fmt: str, study_id: str, exclude_excluded: bool,
               progress: Progress | None, options: dict[str, Any]) -> dict[str, int]:
    """The tables, dictionary and (last) the manifest listing every file, into `out`."""
    pairs = tables.items() if isinstance(tables, Mapping) else tables
    counts: dict[str, int] = {}
    cols: dict[str, list] = {}
    for name, rows in pairs:
        cols[name] = getattr(rows, "columns", None) or (
            columns(name, tables) if isinstance(tables, Mapping) else columns(name))
        spec = {name: cols[name]}
        counts[name] = _WRITERS[fmt](out / f"{name}.{fmt}", [c.name for c in cols[name]], rows,
                                     dictionary.json_columns(spec)[name],
                                     dictionary.column_kinds(spec)[name], progress)
    json_cols, kinds = dictionary.json_columns(cols), dictionary.column_kinds(cols)
    what = {name: describe(name) for name in cols}
    (out / "data-dictionary.md").write_text(dictionary.markdown(cols, what))
    (out / "data-dictionary.csv").write_text(dictionary.csv_text(cols))
    manifest = {
        "study_id": study_id, "format": fmt, "exclude_excluded": exclude_excluded, **options,
        "created_at": datetime.now(UTC).isoformat(), "json_columns": json_cols,
        "column_kinds": kinds, "tables": counts,
        "files": sorted([f"{name}.{fmt}" for name in counts] + list(folder.DICTIONARY_FILES)),
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    return counts


def zip_to(directory: Path, target: Path, on_file: Callable[[str], None] | None = None) -> Path:
    """Zip the export directory into `target` file by file (constant memory; web download)."""
    partial = private_file(target.with_suffix(".part"))  # 0600: a zip may name participants
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(directory.iterdir()):
            if on_file:
                on_file(path.name)
            zf.write(path, path.name)
    partial.replace(target)
    return target
