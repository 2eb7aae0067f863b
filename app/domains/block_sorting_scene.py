"""The block-sorting table as a MuJoCo view of a block-sorting State (paper appendix A.2, Fig. 4b).

Blocks are told apart by colour (blue, pink, yellow) and shape: a cube (square), a hexagonal prism
(polygon) and a trapezoidal prism (trapezoid); a legend names the shapes.
"""

from __future__ import annotations

from pathlib import Path

from app.domains.base import State
from app.domains.block_sorting import NAMES
from app.domains.block_sorting import REACH as RULES_REACH
from app.domains.common_scene import (
    Look,
    Position,
    all_items,
    anchors,
    grid,
    held,
    on_slots,
    reach_places,
)
from app.domains.names import item_name

VERSION = "1"  # bump when this scene's looks or layout change: part of its cache keys
XML = Path(__file__).with_name("block_sorting.xml")
TABLE_ROWS = (0.13, 0.86)  # rows of the frame the table and its labels take (view "table")
REGIONS = ("left", "red", "mid", "green", "right")
STACKS: tuple[str, ...] = ()
ITEM_LABELS = False  # colour and shape say it; the legend names the shapes
PLACE_LABELS = {
    "left": NAMES.places["left"].short,
    "red": NAMES.places["red"].short,
    "mid": NAMES.places["mid"].short,
    "green": NAMES.places["green"].short,
    "right": NAMES.places["right"].short,
    "robot": "Robot",
    "human": "You",
}
REACH = reach_places(RULES_REACH)  # who reaches which region (the rules')
# (shape name, outline in a unit square, y down) for the overlay's legend
LEGEND = (
    ("square", ((0.1, 0.1), (0.9, 0.1), (0.9, 0.9), (0.1, 0.9))),
    ("polygon", ((0.0, 0.5), (0.25, 0.07), (0.75, 0.07), (1.0, 0.5), (0.75, 0.93), (0.25, 0.93))),
    ("trapezoid", ((0.32, 0.15), (0.68, 0.15), (1.0, 0.85), (0.0, 0.85))),
)
SLOT_PITCH = 0.085  # 3 x 3 slots per region, filled in placement order

_COLOURS = {
    "blue": (0.16, 0.36, 0.92, 1.0),
    "pink": (1.0, 0.45, 0.76, 1.0),
    "yellow": (0.98, 0.86, 0.08, 1.0),
}
_SHAPES = {  # shape -> (geom type, mesh, half-extent)
    "square": ("box", "", (0.03, 0.03, 0.03)),
    "polygon": ("mesh", "hexagon", (0.034, 0.0295, 0.03)),
    "trapezoid": ("mesh", "trapezoid", (0.036, 0.026, 0.026)),
}


def look(item: str) -> Look:
    """``pink_trapezoid`` -> a pink trapezoidal prism; unknown names get a grey cube."""
    colour, _, shape = item.partition("_")
    geom, mesh, size = _SHAPES.get(shape, _SHAPES["square"])
    rgba = _COLOURS.get(colour, (0.6, 0.6, 0.6, 1.0))
    return Look(geom, size, rgba, item_name("block_sorting", item), mesh)


def layout(state: State) -> dict[str, Position]:
    """Where every block of `state` is drawn: a 3 x 3 grid per region, or under a hand."""
    places = anchors(XML)
    looks = {i: look(i) for i in all_items(state.locations)}
    placed: dict[str, Position] = {}
    for location, here in state.locations:
        if location in REGIONS:
            slots = grid(places[f"{location}_slot0"], 3, SLOT_PITCH, SLOT_PITCH, 9)
            placed.update(on_slots(here, slots, looks, overflow_dy=3 * SLOT_PITCH))
        elif location in ("robot_hand", "human_hand"):
            placed.update(held(here, places[f"{location}_hold"], looks))
        else:
            raise ValueError(f"block_sorting scene: unknown location {location!r}")
    return placed
