"""The column spec every export table and the data dictionary are built from."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

# Unit of every time column: aware UTC; ISO 8601 with offset in CSV/JSONL, a timestamp in Parquet.
UTC = "UTC (timezone-aware)"


@dataclass(frozen=True)
class Col:
    """One exported column: where it comes from (``table.column`` for its SQL type), its unit."""

    name: str
    meaning: str
    source: str | None = None
    unit: str = ""
    kind: str | None = None  # type when not taken from `source` (int, float, bool, str, json,
    #                          datetime)
    question: dict | None = None  # the survey item a wide answer column holds (REDCap fields)


class Described:
    """Rows that carry their column specs (a table whose columns depend on the study)."""

    def __init__(self, columns: list[Col], rows: Iterable[dict]) -> None:
        self.columns = columns
        self._rows = iter(rows)

    def __iter__(self) -> Iterator[dict]:
        return self._rows
