"""The sandwich station as a MuJoCo view of a sandwich State (paper appendix A.1, Fig. 4a)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from app.domains.base import State
from app.domains.common_scene import (
    Look,
    Position,
    all_items,
    anchors,
    grid,
    held,
    KindLook,
    item_sort_key,
    on_slots,
    stacked,
)

XML = Path(__file__).with_name("sandwich.xml")
STACKS = ("sandwich",)  # locations listed bottom-to-top beside the pile instead of per-item labels
PLACE_LABELS = {
    "storage": "Storage (robot side)",
    "workspace": "Workspace (4 slots)",
    "sandwich": "Sandwich",
    "robot": "Robot",
    "human": "You",
}

# kind -> (geom type, half-extent, rgba, label): shapes and colours a layperson tells apart.
_KINDS: dict[str, KindLook] = {
    "bread_slice": ("box", (0.045, 0.045, 0.008), (0.90, 0.74, 0.47, 1), "bread"),
    "cheese": ("box", (0.038, 0.038, 0.004), (1.00, 0.84, 0.15, 1), "cheese"),
    "ham": ("cylinder", (0.042, 0.042, 0.004), (0.96, 0.62, 0.68, 1), "ham"),
    "bacon": ("box", (0.046, 0.016, 0.004), (0.72, 0.22, 0.17, 1), "bacon"),
    "beef_patty": ("cylinder", (0.043, 0.043, 0.009), (0.42, 0.24, 0.12, 1), "beef"),
    "tomato": ("cylinder", (0.032, 0.032, 0.005), (0.90, 0.14, 0.10, 1), "tomato"),
    "cucumber": ("cylinder", (0.024, 0.024, 0.005), (0.35, 0.68, 0.22, 1), "cucumber"),
}
_UNKNOWN: KindLook = ("box", (0.03, 0.03, 0.01), (0.6, 0.6, 0.6, 1.0), "")


def look(item: str) -> Look:
    """The look of `item` by its kind (``cheese3`` -> cheese), numbered like the action keys."""
    kind, number = item_sort_key(item)
    if kind not in _KINDS:
        shape, size, rgba, _ = _UNKNOWN
        return Look(shape, size, rgba, item)
    shape, size, rgba, label = _KINDS[kind]
    return Look(shape, size, rgba, f"{label} {number}" if number else label)


@cache
def _anchors() -> dict[str, Position]:
    return anchors(XML)


def layout(state: State) -> dict[str, Position]:
    """Where every item of `state` is drawn: a fixed shelf spot per item, slots, pile, hands."""
    a = _anchors()
    items = all_items(state.locations)
    looks = {i: look(i) for i in items}
    home = dict(zip(items, grid(a["storage_slot0"], 4, 0.14, 0.1, len(items)), strict=True))
    slots = [a[f"workspace_slot{k}"] for k in range(4)]
    placed: dict[str, Position] = {}
    for location, here in state.locations:
        if location == "storage":
            placed.update({i: (*home[i][:2], home[i][2] + looks[i].size[2]) for i in here})
        elif location == "workspace":
            placed.update(on_slots(here, slots, looks))
        elif location == "sandwich":
            placed.update(stacked(here, a["sandwich_base"], looks))
        elif location in ("robot_hand", "human_hand"):
            placed.update(held(here, a[f"{location}_hold"], looks))
        else:
            raise ValueError(f"sandwich scene: unknown location {location!r}")
    return placed
