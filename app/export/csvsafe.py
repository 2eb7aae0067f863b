"""Spreadsheet-formula neutralisation for every CSV the platform writes (issue 20).

A spreadsheet runs a cell that begins with ``=``, ``+``, ``-``, ``@``, tab or carriage return as a
formula: a participant's free text, a label or a failed login's username would become a live
``=HYPERLINK(...)`` in an experimenter's spreadsheet. As OWASP's "CSV Injection" page recommends,
such a text cell is written with a single quote in front (spreadsheets show the text, do not run
it) and the csv module quotes cells holding separators or quotes. A text cell that itself begins
with a quote gets one more, so `restore` gives back every raw value exactly. Numbers are not
text and stay as they are (``-1.5`` is a number, not a formula). JSON Lines and Parquet hold the
raw values; `app.export.reader` restores CSV ones.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping
from typing import IO, Any

TRIGGERS = ("=", "+", "-", "@", "\t", "\r")
QUOTE = "'"


def neutralise(value: Any) -> Any:
    """`value` safe to put in a CSV cell: text that a spreadsheet would run gets a leading '."""
    if isinstance(value, str) and value.startswith((*TRIGGERS, QUOTE)):
        return QUOTE + value
    return value


def restore(text: str) -> str:
    """The raw value of a CSV cell written through `neutralise`."""
    return text[1:] if text.startswith(QUOTE) else text


class DictWriter(csv.DictWriter):
    """csv.DictWriter whose every cell goes through `neutralise` (the only CSV writer to use)."""

    def writerow(self, rowdict: Mapping[str, Any]) -> Any:
        return super().writerow({k: neutralise(v) for k, v in rowdict.items()})

    def writerows(self, rowdicts: Iterable[Mapping[str, Any]]) -> None:
        for row in rowdicts:
            self.writerow(row)


def dict_writer(fh: IO[str], fieldnames: Iterable[str]) -> DictWriter:
    """A neutralising DictWriter on `fh`."""
    return DictWriter(fh, fieldnames=list(fieldnames))
