"""A posted HTML form -> (position, kind) and the page kind's payload, so pages and the API agree.

`fields_of` refuses what no page of ours sends (duplicated, binary or oversized fields); the
envelope names the page; the page kind's own parser (app.study.registry) reads the rest. Each
raises `ValueError` with a plain sentence a participant can read.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any

from app.study.forms import IncompleteForm, parse_consent, parse_feedback, parse_survey
from app.study.registry import PAGE_KINDS

__all__ = ["KINDS", "MAX_FIELDS", "IncompleteForm", "fields_of", "parse_consent",
           "parse_envelope", "parse_feedback", "parse_payload", "parse_survey"]

FormItems = Iterable[tuple[str, Any]]

KINDS = PAGE_KINDS.keys()  # a live view: a kind registered later is a kind here too
MAX_FIELDS = 400
MAX_NAME = 300
MAX_VALUE = 4000
_POSITION = re.compile(r"[0-9]{1,9}")


def fields_of(items: FormItems) -> dict[str, str]:
    """One string per field name; a repeated, binary or oversized field is malformed input."""
    fields: dict[str, str] = {}
    for count, (name, value) in enumerate(items, start=1):
        if count > MAX_FIELDS:
            raise ValueError(f"The form has more than {MAX_FIELDS} fields.")
        if not isinstance(name, str) or not isinstance(value, str):
            raise ValueError("The form may contain only text fields.")
        if len(name) > MAX_NAME or len(value) > MAX_VALUE:
            raise ValueError(f"A form field is longer than {MAX_VALUE} characters.")
        if name in fields:
            raise ValueError(f"The form field {name!r} was sent more than once.")
        fields[name] = value
    return fields


def parse_envelope(fields: Mapping[str, str]) -> tuple[int, str]:
    """The hidden `position` and `kind` every participant form carries (the step index)."""
    position = fields.get("position", "").strip()
    kind = fields.get("kind", "").strip()
    if not _POSITION.fullmatch(position):
        raise ValueError("The form lost its page number; please reload the page.")
    if kind not in KINDS:
        raise ValueError("The form lost its page type; please reload the page.")
    return int(position), kind


def parse_payload(kind: str, fields: Mapping[str, str], context: Mapping[str, Any]) -> dict:
    """The payload of the contract for page `kind`, read from the form `fields` by its parser."""
    page_kind = PAGE_KINDS.get(kind)
    if page_kind is None or page_kind.form is None:
        raise ValueError("This page has nothing to submit.")
    return page_kind.form(fields, context)
