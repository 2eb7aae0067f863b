"""Participant-facing names of a domain's items and places, read from its plugin's table (issue 11).

Action labels, the in-words description, alt texts, the task panel and the pictures' item and
place labels all read these tables, so a participant never sees an internal key (``bread_slice1``,
``human_hand``, ``PICK``). Instances of one kind are interchangeable (spec-notes "collapse"): a
pick names the kind ("a bread slice") and a put names the one item in the hand, so no action has
to tell two identical items apart and no name carries an instance number.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from app.domains.recipe import kind_of

__all__ = [
    "DomainNames",
    "Place",
    "describe",
    "item_name",
    "count_text",
    "counted_kinds",
    "kind_of",
    "listing",
    "place_name",
    "recipe_places",
]


@dataclass(frozen=True)
class Place:
    """A location in words: its name, the word for moving into it and the one for out of it."""

    name: str  # "the red bin"
    into: str  # "into"
    out_of: str  # "from"
    heading: str  # "Red bin (robot side)", for the in-words description

    @property
    def short(self) -> str:
        """The heading without its note: the picture's place label ("Middle area")."""
        return self.heading.split(" (", 1)[0]


@dataclass(frozen=True)
class DomainNames:
    """One domain's display table: item kinds (singular, plural) and places."""

    kinds: Mapping[str, tuple[str, str]]
    places: Mapping[str, Place]
    product: str = ""  # the location built in order (listed bottom to top), if any
    describe_order: tuple[str, ...] = ()
    capacity: Mapping[str, int] = field(default_factory=dict)
    counted: frozenset[str] = frozenset()  # kinds with numbered, interchangeable instances


def recipe_places(product: str, word: str) -> dict[str, Place]:
    """The places of a storage / workspace / product station (sandwich, pizza)."""
    return {
        "storage": Place("the storage shelf", "back on", "from", "Storage shelf (robot side)"),
        "workspace": Place("the shared workspace", "into", "from", "Shared workspace"),
        product: Place(f"the {word}", "on", "from", word.capitalize()),
        "robot_hand": Place("the robot's hand", "into", "from", "Robot's hand"),
        "human_hand": Place("your hand", "into", "from", "Your hand"),
    }


def _table(domain: str) -> DomainNames:
    """`domain`'s names table, from its plugin's words layer (ValueError when it has none)."""
    # deferred: app.domains imports this module before it defines get_plugin
    from app.domains import get_plugin

    return get_plugin(domain).require("words", why="names of items and places").words.names


def item_name(domain: str, item: str, plural: bool = False) -> str:
    """The plain name of an item or kind (``bread_slice2`` -> "bread slice"), without article."""
    singular, many = _table(domain).kinds.get(kind_of(item), (kind_of(item).replace("_", " "),) * 2)
    return many if plural else singular


def place_name(domain: str, location: str) -> Place:
    """The words for `location` ("the middle area", onto / from)."""
    place = _table(domain).places.get(location)
    if place is None:
        word = location.replace("_", " ")
        return Place(f"the {word}", "onto", "from", word.capitalize())
    return place


def counted_kinds(domain: str) -> frozenset[str]:
    """Kinds of `domain` that come as numbered instances (a key naming the kind means "one")."""
    return _table(domain).counted


def count_text(domain: str, kind: str, n: int) -> str:
    """``2 bread slices``, ``1 beef patty``."""
    return f"{n} {item_name(domain, kind, plural=n != 1)}"


def listing(domain: str, items: tuple[str, ...], ordered: bool = False) -> str:
    """Items in words: in order one by one (a built product), else counted per kind."""
    if not items:
        return "empty"
    if ordered:
        return ", ".join(item_name(domain, i) for i in items)
    counts = Counter(kind_of(i) for i in items)
    if all(n == 1 and k not in _table(domain).counted for k, n in counts.items()):
        return ", ".join(item_name(domain, i) for i in sorted(items, key=_kind_rank(domain)))
    order = [k for k in _table(domain).kinds if k in counts] + sorted(
        k for k in counts if k not in _table(domain).kinds)
    return ", ".join(count_text(domain, k, counts[k]) for k in order)


def held_text(domain: str, items: tuple[str, ...]) -> str:
    """What a hand holds: "a cheese slice", "the beef patty", or "nothing"."""
    if not items:
        return "nothing"
    return ", ".join(
        f"{'a' if kind_of(i) in _table(domain).counted else 'the'} {item_name(domain, i)}"
        for i in items)


def _kind_rank(domain: str):
    order = {k: i for i, k in enumerate(_table(domain).kinds)}
    return lambda item: (order.get(kind_of(item), len(order)), item)


def describe(domain: str, locations: Mapping[str, Iterable[str]]) -> str:
    """Where everything is, in words, one line per place (the product bottom to top)."""
    table = _table(domain)
    lines = []
    for loc in table.describe_order or tuple(locations):
        items = tuple(locations.get(loc, ()))
        place = place_name(domain, loc)
        heading = place.heading
        if loc == table.product:
            heading += " (first added first)"
        elif loc in table.capacity:
            heading += f" ({len(items)} of {table.capacity[loc]} places used)"
        if loc.endswith("_hand"):
            text = held_text(domain, items)
        else:
            text = listing(domain, items, loc == table.product)
        lines.append(f"{heading}: {text}")
    return "\n".join(lines)
