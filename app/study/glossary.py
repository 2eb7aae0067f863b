"""One-line definitions of the words the preference options use (issue 23): "before", the
places they name. Shown on the preference page, before the participant has seen the table."""

from __future__ import annotations

import re

from app.domains import get_plugin
from app.domains.names import place_name

_BEFORE = re.compile(r"^(\w+) before (\w+)", re.IGNORECASE)


def preference_notes(domain: str, descriptions: list[str]) -> list[str]:
    """The definitions the options of `domain` need, each one sentence, in a fixed order."""
    text = " ".join(descriptions)
    notes: list[str] = []
    example = next((m for d in descriptions if (m := _BEFORE.match(d))), None)
    if example is not None:
        first, then = example.group(1), example.group(2).lower()
        product = _product(domain)
        notes.append(f"“{first} before {then}” means every {first.lower()} item goes on "
                     f"{product} before the first {then} item does, not just one of them.")
    words = _words(domain)
    if words is not None and words.preference_notes is not None:
        notes += words.preference_notes(text)  # the domain's own places (its words layer)
    return notes


def _words(domain: str):
    return get_plugin(domain).words


def _product(domain: str) -> str:
    """"the sandwich" / "the pizza", or "the table" for a domain without a product."""
    product = get_plugin(domain).require("words", why="place names").words.names.product
    return place_name(domain, product).name if product else "the table"
