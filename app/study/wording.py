"""Plain-language text for participants: action labels, the goal and the state in words.

Every word comes from the domain's display table (`app.domains.names`), so the action labels,
the in-words description, alt texts and the task panel agree, and no internal key
(``PICK``, ``bread_slice1``, ``storage`` as a place name) reaches a participant.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from app.domains import names
from app.domains.names import item_name, place_name

WAIT_TEXT = "Wait (do nothing this step)"


def _article(domain: str, item: str) -> str:
    """"a" for a key naming a kind with several instances ("one of them"), else "the"."""
    return "a" if item in names.counted_kinds(domain) else "the"


def action_text(domain: str, key: str) -> str:
    """A sentence for one action key in `domain`; unknown shapes say so without the key."""
    parts = key.split()
    if parts == ["WAIT"]:
        return WAIT_TEXT
    if len(parts) != 3 or parts[0] not in ("PICK", "PUT", "PLACE"):
        return "An action this page does not know"
    verb, item, location = parts
    thing = f"{_article(domain, item)} {item_name(domain, item)}"
    place = place_name(domain, location)
    if verb == "PICK":
        verb_word = "Take" if place.out_of == "out of" else "Pick up"
        return f"{verb_word} {thing} {place.out_of} {place.name}"
    return f"Put the {item_name(domain, item)} {place.into} {place.name}"


def action_entry(domain: str, key: str) -> dict[str, str]:
    """The ``{"key", "text"}`` pair page contexts carry (the key is the form value only)."""
    return {"key": key, "text": action_text(domain, key)}


def state_text(domain: str, state: Mapping[str, Any]) -> str:
    """Where everything is, in words (a state dict as the domain stores it)."""
    locations = {k: v for k, v in state.items() if isinstance(v, list)}
    return names.describe(domain, locations)


def recipe_rows(domain: str, state: Mapping[str, Any], product: str) -> list[dict[str, Any]]:
    """The target recipe per goal class: name with count, how many are on the product already."""
    from app.domains import get_domain

    dom = get_domain(domain)
    on_product: dict[str, int] = {}
    for item in state.get(product, []):
        cls = dom.goal_class(item)
        on_product[cls] = on_product.get(cls, 0) + 1
    rows = []
    for cls, n in (state.get("recipe") or {}).items():
        kind = _class_kind(dom, cls)
        done = min(on_product.get(cls, 0), n)
        rows.append({"text": names.count_text(domain, kind, n), "need": n, "done": done,
                     "complete": done >= n})
    return rows


def _class_kind(dom: Any, cls: str) -> str:
    """The item kind a goal class counts (``bread`` -> ``bread_slice``)."""
    return next((k for k, c in dom.spec.goal_class.items() if c == cls), cls)


def product_text(domain: str, items: list[str]) -> str:
    """What is on the product, in order (for the round summary)."""
    return ", ".join(item_name(domain, i) for i in items) or "nothing"
