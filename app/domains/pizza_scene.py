"""The pizza station as a MuJoCo view of a pizza State (paper appendix, pizza-making task).

The same station as the sandwich: shelf, 4-slot workspace, robot on the storage side, the human's
hand on the pizza side; toppings spread over the pizza in placement order instead of piling up.
"""

from __future__ import annotations

from collections.abc import Sequence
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
    ringed,
    station_layout,
)
from app.domains.names import item_name
from app.domains.pizza import NAMES

VERSION = "1"  # bump when this scene's looks or layout change: part of its cache keys
XML = Path(__file__).with_name("pizza.xml")
TABLE_ROWS = (0.13, 0.90)  # rows of the frame the table and its labels take (view "table")
STACKS = ("pizza",)  # listed in placement order under the pizza's name
PLACE_LABELS = {
    "storage": NAMES.places["storage"].short,
    "workspace": NAMES.places["workspace"].short + " (4 places)",
    "pizza": NAMES.places["pizza"].short,
    "robot": "Robot",
    "human": "You",
}
# who reaches which place (the rules: only the robot the shelf, only the participant the pizza)
REACH = reach_places({"robot": ("storage", "workspace"), "human": ("workspace", "pizza")})

# kind -> (geom type, half-extent, rgba, label); the order is the storage shelf's, row by row.
_KINDS: dict[str, KindLook] = {
    "sauce": ("cylinder", (0.036, 0.036, 0.005), (0.80, 0.10, 0.05, 1.0), "sauce"),
    "cheese": ("box", (0.032, 0.032, 0.006), (1.00, 0.93, 0.22, 1.0), "cheese"),
    "ham": ("box", (0.03, 0.03, 0.004), (0.96, 0.62, 0.68, 1.0), "ham"),
    "pepperoni": ("cylinder", (0.028, 0.028, 0.004), (0.70, 0.12, 0.10, 1.0), "pepperoni"),
    "sausage": ("ellipsoid", (0.036, 0.015, 0.012), (0.52, 0.30, 0.16, 1.0), "sausage"),
    "broccoli": ("ellipsoid", (0.026, 0.026, 0.02), (0.12, 0.48, 0.15, 1.0), "broccoli"),
    "greenpepper": ("box", (0.036, 0.01, 0.005), (0.35, 0.85, 0.20, 1.0), "green pepper"),
    "blackolive": ("cylinder", (0.016, 0.016, 0.007), (0.08, 0.08, 0.08, 1.0), "black olive"),
    "mushroom": ("ellipsoid", (0.026, 0.026, 0.012), (0.86, 0.79, 0.66, 1.0), "mushroom"),
    "pineapple": ("cylinder", (0.021, 0.021, 0.01), (0.96, 0.58, 0.02, 1.0), "pineapple"),
}


def look(item: str) -> Look:
    """The look of `item` by its kind (``sauce2``), in the action labels' words (no number:
    no action names an instance, app.domains.names)."""
    return kind_look(item, _KINDS, label=item_name("pizza", item))


def _spread(items: Sequence[str], centre: Position, looks: dict[str, Look]) -> dict[str, Position]:
    """Centre, then 6 spots at 6.5 cm and 9 at 11.5 cm: 16 toppings fit on the 14.5 cm pizza."""
    return ringed(items, centre, looks, rings=((0.0, 1), (0.065, 6), (0.115, 9)))


def layout(state: State) -> dict[str, Position]:
    """Where every item of `state` is drawn: shelf spot, workspace slot, on the pizza, a hand."""
    looks = {i: look(i) for i in all_items(state.locations)}
    return station_layout(state.locations, anchors(XML), looks, tuple(_KINDS), "pizza", _spread)
