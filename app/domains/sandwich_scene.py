"""The sandwich station as a MuJoCo view of a sandwich State (paper appendix A.1, Fig. 4a)."""

from __future__ import annotations

from pathlib import Path

from app.domains.base import State
from app.domains.common_scene import (
    KindLook,
    Look,
    Position,
    all_items,
    anchors,
    kind_look,
    reach_places,
    stacked,
    station_layout,
)
from app.domains.names import item_name
from app.domains.sandwich import NAMES

VERSION = "1"  # bump when this scene's looks or layout change: part of its cache keys
XML = Path(__file__).with_name("sandwich.xml")
TABLE_ROWS = (0.13, 0.90)  # rows of the frame the table and its labels take (view "table")
STACKS = ("sandwich",)  # locations listed bottom-to-top beside the pile instead of per-item labels
PLACE_LABELS = {  # label site suffix -> text
    "storage": NAMES.places["storage"].short,
    "workspace": NAMES.places["workspace"].short + " (4 places)",
    "sandwich": NAMES.places["sandwich"].short,
    "robot": "Robot",
    "human": "You",
}
# who reaches which place (the rules: only the robot the shelf, only the participant the plate)
REACH = reach_places({"robot": ("storage", "workspace"), "human": ("workspace", "sandwich")})

# kind -> (geom type, half-extent, rgba, label): shapes and colours a layperson tells apart;
# the order is the storage shelf's, row by row.
_KINDS: dict[str, KindLook] = {
    "bread_slice": ("box", (0.045, 0.045, 0.008), (0.90, 0.74, 0.47, 1.0), "bread"),
    "cheese": ("box", (0.038, 0.038, 0.004), (1.00, 0.84, 0.15, 1.0), "cheese"),
    "ham": ("cylinder", (0.042, 0.042, 0.004), (0.96, 0.62, 0.68, 1.0), "ham"),
    "bacon": ("box", (0.046, 0.016, 0.004), (0.72, 0.22, 0.17, 1.0), "bacon"),
    "beef_patty": ("cylinder", (0.043, 0.043, 0.009), (0.42, 0.24, 0.12, 1.0), "beef"),
    "tomato": ("cylinder", (0.032, 0.032, 0.005), (0.90, 0.14, 0.10, 1.0), "tomato"),
    "cucumber": ("cylinder", (0.024, 0.024, 0.005), (0.35, 0.68, 0.22, 1.0), "cucumber"),
}


def look(item: str) -> Look:
    """The look of `item` by its kind (``cheese3``), in the action labels' words (no number:
    no action names an instance, app.domains.names)."""
    return kind_look(item, _KINDS, label=item_name("sandwich", item))


def layout(state: State) -> dict[str, Position]:
    """Where every item of `state` is drawn: shelf spot, workspace slot, the pile, a hand."""
    looks = {i: look(i) for i in all_items(state.locations)}
    return station_layout(state.locations, anchors(XML), looks, tuple(_KINDS), "sandwich", stacked)
