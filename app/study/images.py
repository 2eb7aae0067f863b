"""Which stored state an image reference names (``e<episode>t<t>``: the state before step t)."""

from __future__ import annotations

import re
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.engine import read_only
from app.db.models import Episode, Step
from app.study.flow import FlowError, session_by_token

_REF = re.compile(r"^e(\d{1,12})t(\d{1,6})$")


def image_state(db: Session, token: str, ref: str) -> tuple[str, dict[str, Any], tuple]:
    """(domain, state dict, highlight) of image `ref` of the token's session; 404 otherwise."""
    match = _REF.match(ref)
    if match is None:
        raise FlowError(404, "unknown image")
    episode_id, t = int(match[1]), int(match[2])
    try:
        read_only(db)
        sess = session_by_token(db, token)
        ep = db.get(Episode, episode_id)
        if ep is None or ep.session_id != sess.id:
            raise FlowError(404, "unknown image")
        found = _state_at(db, sess, ep, t)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    if found is None:
        raise FlowError(404, "unknown image")
    return ep.domain, found[0], found[1]


def _state_at(db: Session, sess: Any, ep: Episode, t: int):
    pending = sess.pending
    if pending and pending["episode_id"] == ep.id and t == pending["t"] + 1:
        return pending["state_after"], _highlight(ep.current_state, pending)
    if t > ep.steps_done:
        return None
    if t == 0:  # no step before it to read
        return (ep.current_state if ep.steps_done == 0 else ep.initial_state), ()
    step = db.scalars(select(Step).where(Step.episode_id == ep.id, Step.t == t - 1)).first()
    if step is None:
        return None
    after = {"robot_action": step.robot_action, "human_action": step.human_action,
             "robot_blocked": step.robot_blocked, "state_after": step.state_after}
    return step.state_after, _highlight(step.state_before, after)


def _highlight(before: dict, step: dict) -> tuple[str, ...]:
    """Items whose place changed, tagged with the agent whose action names them."""
    moved = _places(before) ^ _places(step["state_after"])
    items = sorted({item for item, _ in moved})
    tags = []
    for item in items:
        agent = "robot" if _names(step["robot_action"], item) and not step.get(
            "robot_blocked") else "human"
        tags.append(f"{agent}:{item}")
    return tuple(tags)


def _places(state: dict) -> set[tuple[str, str]]:
    out = set()
    for loc, items in state.items():
        if isinstance(items, list):
            out.update((str(i), loc) for i in items)
    return out


def _names(key: str, item: str) -> bool:
    parts = key.split()
    return len(parts) == 3 and (parts[1] == item or parts[1] == item.rstrip("0123456789"))
