"""Plain-language text for participants: action labels, the goal and the state in words.

Every word comes from the domain's display table (`app.domains.names`), so the action labels,
the in-words description, alt texts and the task panel agree, and no internal key
(``PICK``, ``bread_slice1``, ``storage`` as a place name) reaches a participant.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from app.domains import names
from app.domains.common_scene import REACH_WORDS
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


def reach_text(domain: str, reach: Mapping[str, str]) -> str:
    """Who reaches which place, in words ("Only the robot reaches: Storage shelf. ...")."""
    said = []
    for who in ("robot", "both", "human"):
        places = [place_name(domain, p).heading for p, w in reach.items() if w == who]
        if places:
            said.append(f"{REACH_WORDS[who].capitalize()}: {', '.join(places)}.")
    return " ".join(said)
