"""What a participant reads of toolbox packing: tool and place names, the goal, the summary."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from app.domains.names import DomainNames, Place
from app.domains.plugin import Words
from implied_toolbox.rules import TOOLS

NAMES = DomainNames(
    kinds=MappingProxyType({
        "hammer": ("hammer", "hammers"),
        "wrench": ("wrench", "wrenches"),
        "screwdriver": ("screwdriver", "screwdrivers"),
        "tape": ("roll of tape", "rolls of tape"),
        "pliers": ("pliers", "pliers"),
    }),
    places=MappingProxyType({
        "bench": Place("the workbench", "onto", "from", "Workbench (robot side)"),
        "tray": Place("the hand-over tray", "onto", "from", "Hand-over tray (shared)"),
        "toolbox": Place("the toolbox", "into", "out of", "Toolbox (your side)"),
        "robot_hand": Place("the robot's hand", "into", "from", "Robot's hand"),
        "human_hand": Place("your hand", "into", "from", "Your hand"),
    }),
    describe_order=("bench", "tray", "toolbox", "robot_hand", "human_hand"),
)


def goal(state: Mapping[str, Any], rule: str) -> dict[str, Any]:
    """The task panel's goal: pack every tool; how many are in the toolbox already."""
    return {"text": f"Pack all {len(TOOLS)} tools into the toolbox, the way your preference "
                    "(below) says.", "rows": [], "done": len(state.get("toolbox", [])),
            "total": len(TOOLS), "progress": "In the toolbox", "unit": "tools"}


def summary(state: Mapping[str, Any]) -> str:
    """What one finished round packed, in packing order."""
    packed = [NAMES.kinds[t][0] for t in state.get("toolbox", [])]
    return f"The toolbox has: {', '.join(packed) or 'nothing'}."


WORDS = Words(NAMES, goal, summary, preference_heading="how to pack")
