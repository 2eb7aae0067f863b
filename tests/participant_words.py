"""The internal keys no participant-visible text may contain (issue 11 item 5), for every test."""

from __future__ import annotations

import re

# Key syntax (``_``, upper-case verbs), instance numbers glued to a word (``slice1``, ``cheese 1``
# is caught as "cheese 1" below), internal place names (``storage`` other than "storage shelf",
# ``mid``, ``human hand``) and the run-together pizza kinds.
_PATTERNS = (
    r"_",
    r"\b(?:PICK|PUT|PLACE|WAIT)\b",
    r"[A-Za-z]\d",
    r"\b(?:bread slice|cheese|sauce|tomato|cucumber) \d",
    r"(?i:\bstorage\b)(?! shelf)",
    r"(?i:\bmid\b)",
    r"(?i:\bhuman hand\b|\brobot hand\b)",
    r"(?i:greenpepper|blackolive|beef patty\d)",
)
INTERNAL = re.compile("|".join(_PATTERNS))


def internal_words(text: str) -> list[str]:
    """The internal keys found in `text` (an empty list for a participant-facing text)."""
    return [m.group(0) for m in INTERNAL.finditer(text)]
