"""What a robot command says about its motion: the words, the item and where it goes.

Positions are the scene's (metres, the MuJoCo station of the domain): the item's place before the
step and after the robot's action alone, so a controller can map them onto its own table frame.
"""

from __future__ import annotations

from typing import Any

from app.domains import get_domain
from app.render import scene_module
from app.study.pending import PendingStep
from app.study.wording import action_text as words


def action_text(domain: str, key: str, blocked: bool) -> str:
    """The action in words (a blocked action is said to be skipped)."""
    text = words(domain, key)
    return f"{text} (blocked by the participant's action: do not move)" if blocked else text


def of_step(domain: str, pending: PendingStep, before: dict[str, Any]) -> dict[str, Any]:
    """{item, from, to, from_location, to_location} of the robot's move ({} for a WAIT/no-op)."""
    if pending.robot_blocked or pending.robot_action == "WAIT":
        return {}
    dom = get_domain(domain)
    state = dom.state_from_dict(before)
    after, _ = dom.step_outcome(state, pending.robot_action, "WAIT")
    moved = [i for loc, items in state.locations for i in items if after.where(i) != loc]
    if not moved:
        return {}
    item = moved[0]
    scene = scene_module(domain)
    start, end = scene.layout(state)[item], scene.layout(after)[item]
    return {"item": item, "from_location": state.where(item), "to_location": after.where(item),
            "from": [round(float(v), 4) for v in start], "to": [round(float(v), 4) for v in end]}
