"""Pages of the dashboard's sessions table (issue 20): a flood of starts cannot bloat the page.

1,500 anonymous sessions grew a study page from 410 KB to 1.4 MB, and it refreshes every 5 s.
The table shows `SESSIONS_PER_PAGE` rows (newest first) with links to the others; the cell
counts above it still count every session.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

SESSIONS_PER_PAGE = 100


@dataclass(frozen=True)
class Paged:
    """One page of rows and where it sits in all of them."""

    rows: list[Any]
    offset: int
    total: int
    size: int

    @property
    def previous(self) -> int | None:
        return max(0, self.offset - self.size) if self.offset > 0 else None

    @property
    def next(self) -> int | None:
        return self.offset + self.size if self.offset + self.size < self.total else None


def page_of(rows: list[Any], offset: int, size: int = SESSIONS_PER_PAGE) -> Paged:
    """The rows from `offset` (clamped into range), at most `size` of them."""
    offset = min(max(0, offset), max(0, (len(rows) - 1) // size * size))
    return Paged(rows[offset:offset + size], offset, len(rows), size)
