"""The data dictionary: ``data-dictionary.md`` for people and ``data-dictionary.csv`` for code.

Types come from the SQLAlchemy models (``Col.source`` = ``table.column``) so the dictionary
follows the schema; derived columns state their type in the spec. The CSV has one row per
exported column (table, column, type, kind, unit, meaning, source) and, for the survey answers
of ``participants_wide``, REDCap-like item fields (form, field type, label, choices, bounds)
and the study versions that asked the item in that form.
"""

from __future__ import annotations

import io
from datetime import datetime

from app.db.base import Base
from app.export import csvsafe
from app.export.columns import Col

_JSON_NOTE = "JSON (lists/objects; a JSON string in CSV and Parquet)"
CSV_FIELDS = ("table", "column", "type", "kind", "unit", "meaning", "source", "form_name",
              "field_type", "field_label", "choices", "required", "min", "max",
              "study_versions")


def _sql_column(col: Col):  # noqa: ANN202
    table, name = col.source.split(".")
    return Base.metadata.tables[table].c[name]


def column_type(col: Col) -> str:
    """SQL type of the source column (plus nullability), or the spec's own kind."""
    if col.source is None:
        return col.kind or "str"
    column = _sql_column(col)
    kind = "JSON" if column.type.__class__.__name__ == "JSON" else str(column.type.compile())
    return kind + (", nullable" if column.nullable else "")


def is_json(col: Col) -> bool:
    """Whether values are lists/objects (encoded as JSON text in flat formats)."""
    return col.kind == "json" or (col.source is not None and column_type(col).startswith("JSON"))


def column_kind(col: Col) -> str:
    """int | float | bool | str | json | datetime: how a flat-file reader restores the value."""
    if is_json(col):
        return "json"
    if col.source is None:
        return col.kind or "str"
    if col.kind is not None:
        return col.kind
    try:
        python = _sql_column(col).type.python_type
    except NotImplementedError:
        return "str"
    if python is datetime:
        return "datetime"
    return {int: "int", float: "float", bool: "bool"}.get(python, "str")


def column_kinds(columns: dict[str, list[Col]]) -> dict[str, dict[str, str]]:
    """Per table, per column, its `column_kind`."""
    return {name: {c.name: column_kind(c) for c in cols} for name, cols in columns.items()}


def json_columns(columns: dict[str, list[Col]]) -> dict[str, list[str]]:
    """Per table, the columns holding JSON values (the reader decodes them)."""
    return {name: [c.name for c in cols if is_json(c)] for name, cols in columns.items()}


def cell(text: object) -> str:
    """Text safe inside a Markdown table cell: pipes escaped, line breaks as spaces."""
    return " ".join(str(text).split()).replace("\\", "\\\\").replace("|", "\\|")


def _source(col: Col) -> str:
    return f"`{col.source}`" if col.source else "derived"


def markdown(columns: dict[str, list[Col]], what: dict[str, str]) -> str:
    """The data dictionary as Markdown: one table per export table, one row per column."""
    lines = [
        "# Data dictionary",
        "",
        "Generated from the SQLAlchemy models by `app/export/dictionary.py`. Tables are long",
        "format and join on stable ids: `session_id`, `episode_id`, `step_id`, `update_id`;",
        "`participants_wide` has one row per session. The same rows are in",
        "`data-dictionary.csv` (with REDCap-like fields for the survey items).",
        f"Types are SQL types; {_JSON_NOTE}. Times are UTC and timezone-aware: ISO 8601 with",
        "offset (`+00:00`) in CSV and JSON Lines, `timestamp[us, tz=UTC]` in Parquet.",
        "In CSV files a text cell that begins with `=`, `+`, `-`, `@`, a tab, a carriage return",
        "or `'` is written with one `'` in front, so a spreadsheet shows it as text and never",
        "runs it as a formula (OWASP, CSV injection); numbers are written as they are. Drop",
        "that one leading `'` to get the raw value (`app.export.csvsafe.restore`); JSON Lines",
        "and Parquet hold the raw values unchanged.",
        "",
    ]
    for name, cols in columns.items():
        text = what.get(name, "")
        lines += [f"## {name}", "", cell(text[:1].upper() + text[1:] + "."), "",
                  "| column | type | unit | meaning | source |", "|---|---|---|---|---|"]
        for c in cols:
            lines.append(f"| `{cell(c.name)}` | {cell(column_type(c))} | {cell(c.unit or '–')} "
                         f"| {cell(_meaning(c))} | {cell(_source(c))} |")
        lines.append("")
    return "\n".join(lines)


def _meaning(col: Col) -> str:
    q = col.question
    if not q:
        return col.meaning
    extra = f" ({q['type']}"
    if q.get("choices"):
        extra += ": " + " | ".join(q["choices"])
    return col.meaning + extra + ")"


def rows(columns: dict[str, list[Col]]) -> list[dict[str, str]]:
    """One dictionary row per exported column (the CSV's rows)."""
    out = []
    for name, cols in columns.items():
        for c in cols:
            q = c.question or {}
            choices = " | ".join(f"{i + 1}, {v}" for i, v in enumerate(q.get("choices") or []))
            out.append({
                "table": name, "column": c.name, "type": column_type(c), "kind": column_kind(c),
                "unit": c.unit, "meaning": c.meaning, "source": c.source or "derived",
                "form_name": q.get("survey", ""),
                "field_type": {"select": "dropdown"}.get(q.get("type", ""), q.get("type", "")),
                "field_label": q.get("wording", ""), "choices": choices,
                "required": "" if not q else ("y" if q.get("required") else ""),
                "min": "" if q.get("min") is None else f"{q['min']:g}",
                "max": "" if q.get("max") is None else f"{q['max']:g}",
                "study_versions": " | ".join(str(v) for v in q.get("versions") or []),
            })
    return out


def csv_text(columns: dict[str, list[Col]]) -> str:
    """``data-dictionary.csv``: `rows` with a header (choices REDCap style: ``1, A | 2, B``)."""
    buffer = io.StringIO()
    writer = csvsafe.dict_writer(buffer, CSV_FIELDS)
    writer.writeheader()
    writer.writerows(rows(columns))
    return buffer.getvalue()
