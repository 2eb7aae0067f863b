"""Toolbox packing as a MuJoCo view: workbench, hand-over tray, toolbox; the platform adds the
arm rig (app/domains/rig.py) and draws the labels (app/render/overlay.py)."""

from __future__ import annotations

from pathlib import Path

from app.domains.base import State
from app.domains.common_scene import Look, Position, anchors, grid, held, on_slots, reach_places
from implied_toolbox.rules import REACH as RULES_REACH
from implied_toolbox.rules import TOOLS
from implied_toolbox.words import NAMES

VERSION = "1"  # bump when the looks or the layout change: part of every frame's cache key
XML = Path(__file__).with_name("toolbox.xml")
TABLE_ROWS = (0.13, 0.90)  # the rows of the frame the "table" view keeps
STACKS: tuple[str, ...] = ()
PLACE_LABELS = {
    "bench": NAMES.places["bench"].short,
    "tray": NAMES.places["tray"].short,
    "toolbox": NAMES.places["toolbox"].short,
    "robot": "Robot",
    "human": "You",
}
REACH = reach_places(RULES_REACH)  # who reaches which place (the rules')

_LOOKS = {  # tool -> (geom type, half-extent, rgba): shape and colour tell them apart
    "hammer": ("box", (0.045, 0.018, 0.015), (0.45, 0.25, 0.12, 1.0)),
    "wrench": ("box", (0.042, 0.012, 0.006), (0.55, 0.62, 0.72, 1.0)),
    "screwdriver": ("cylinder", (0.012, 0.012, 0.04), (0.98, 0.80, 0.10, 1.0)),
    "tape": ("cylinder", (0.03, 0.03, 0.012), (0.95, 0.95, 0.92, 1.0)),
    "pliers": ("box", (0.035, 0.02, 0.008), (0.15, 0.55, 0.25, 1.0)),
}


def look(item: str) -> Look:
    """The tool's shape and colour, labelled with the participant's name for it."""
    shape, size, rgba = _LOOKS.get(item, ("box", (0.03, 0.03, 0.01), (0.6, 0.6, 0.6, 1.0)))
    return Look(shape, size, rgba, NAMES.kinds.get(item, (item,))[0])


def layout(state: State) -> dict[str, Position]:
    """Bench: a fixed spot per tool; tray and toolbox: slots in placement order; hands: held."""
    places = anchors(XML)
    looks = {i: look(i) for _, items in state.locations for i in items}
    home = dict(zip(TOOLS, grid(places["bench_slot0"], 3, 0.16, 0.12, len(TOOLS)), strict=True))
    tray = [places[f"tray_slot{k}"] for k in range(3)]
    box = grid(places["toolbox_slot0"], 3, 0.11, 0.09, 6)
    placed: dict[str, Position] = {}
    for location, here in state.locations:
        if location == "bench":
            placed.update({i: (*home[i][:2], home[i][2] + looks[i].size[2]) for i in here})
        elif location == "tray":
            placed.update(on_slots(here, tray, looks))
        elif location == "toolbox":
            placed.update(on_slots(here, box, looks))
        elif location in ("robot_hand", "human_hand"):
            placed.update(held(here, places[f"{location}_hold"], looks))
        else:
            raise ValueError(f"toolbox scene: unknown location {location!r}")
    return placed
