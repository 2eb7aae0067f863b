"""One-line definitions of the words the preference options use (issue 23): "before", the
places they name. Shown on the preference page, before the participant has seen the table."""

from __future__ import annotations

import re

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
    if "workspace" in text:
        word = "workspace/on-pizza area" if "workspace/on-pizza area" in text else "workspace"
        shared, shelf = place_name(domain, "workspace").name, place_name(domain, "storage").name
        notes.append(f"“The {word}” is {shared} between {shelf} and you: the robot puts "
                     "ingredients there and you take them from there; it holds at most four.")
    if re.search(r"\bto (red|green)\b", text):
        notes.append("“To red” means into the red bin, “to green” into the green bin; the robot "
                     "reaches only the red bin, you only the green one, the middle area is shared. "
                     "“All other blocks either”: either bin is fine for the blocks not named.")
    return notes


def _product(domain: str) -> str:
    """"the sandwich" / "the pizza", or "the table" for a domain without a product."""
    from app.domains import get_plugin

    product = get_plugin(domain).require("words", why="place names").words.names.product
    return place_name(domain, product).name if product else "the table"
