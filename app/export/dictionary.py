"""``data-dictionary.md``: every exported column with its type, unit and meaning.

Types come from the SQLAlchemy models (``Col.source`` = ``table.column``) so the dictionary
follows the schema; derived columns state their type in the spec.
"""

from __future__ import annotations

from app.db.base import Base
from app.export.tables import TABLES, Col

_JSON_NOTE = "JSON (lists/objects; a JSON string in CSV and Parquet)"


def column_type(col: Col) -> str:
    """SQL type of the source column (plus nullability), or the spec's own kind."""
    if col.source is None:
        return col.kind or "str"
    table, name = col.source.split(".")
    column = Base.metadata.tables[table].c[name]
    kind = "JSON" if column.type.__class__.__name__ == "JSON" else str(column.type.compile())
    return kind + (", nullable" if column.nullable else "")


def is_json(col: Col) -> bool:
    """Whether values are lists/objects (encoded as JSON text in flat formats)."""
    return col.kind == "json" or (col.source is not None and column_type(col).startswith("JSON"))


def column_kind(col: Col) -> str:
    """int | float | bool | str | json: how a flat-file reader restores the value."""
    if is_json(col):
        return "json"
    if col.source is None:
        return col.kind or "str"
    table, name = col.source.split(".")
    try:
        python = Base.metadata.tables[table].c[name].type.python_type
    except NotImplementedError:
        return "str"
    return {int: "int", float: "float", bool: "bool"}.get(python, "str")


def column_kinds() -> dict[str, dict[str, str]]:
    """Per table, per column, its `column_kind`."""
    return {name: {c.name: column_kind(c) for c in cols} for name, (cols, _, _) in TABLES.items()}


def json_columns() -> dict[str, list[str]]:
    """Per table, the columns holding JSON values (the reader decodes them)."""
    return {name: [c.name for c in cols if is_json(c)] for name, (cols, _, _) in TABLES.items()}


def markdown() -> str:
    """The data dictionary as Markdown."""
    lines = [
        "# Data dictionary",
        "",
        "Generated from the SQLAlchemy models by `app/export/dictionary.py`. Tables are long",
        "format and join on stable ids: `session_id`, `episode_id`, `step_id`, `update_id`.",
        f"Types are SQL types; {_JSON_NOTE}. Times are ISO 8601; server times are UTC.",
        "",
    ]
    for name, (cols, _, what) in TABLES.items():
        lines += [f"## {name}", "", what[:1].upper() + what[1:] + ".", "",
                  "| column | type | unit | meaning | source |", "|---|---|---|---|---|"]
        for c in cols:
            lines.append(
                f"| `{c.name}` | {column_type(c)} | {c.unit or '–'} | {c.meaning} "
                f"| {('`' + c.source + '`') if c.source else 'derived'} |"
            )
        lines.append("")
    return "\n".join(lines)
