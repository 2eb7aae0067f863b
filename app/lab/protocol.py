"""The robot bridge's messages: JSON objects with a ``type``, one per WebSocket text frame.

Executor → server: ``hello`` (first; carries the device token), ``ping`` (every
``heartbeat_seconds``), ``accepted`` / ``done`` / ``failed`` (answers naming the command ``id``,
its ``session`` and ``step``), ``press`` (a button on the robot side: a bridge topic),
``human_action`` (the participant's action as the lab's perception saw it, instead of the console).
Server → executor: ``welcome``, ``command``, ``ack`` (an answer is stored: stop re-sending it),
``refused`` (an answer or message that was not used, with the reason), ``stop``, ``pong``.

At most once: a command's ``id`` names its session, step and attempt and never changes, and a
re-delivery (after a reconnect or a server restart) carries the same id. A conforming executor
keeps the ids it has started with their outcome; on a known id it never moves again, it re-sends
the outcome it has (or nothing while still moving). Never lost: the server re-delivers every
command without a stored final answer on each hello; the executor re-sends each answer until it
gets the ``ack``.
"""

from __future__ import annotations

import json
from typing import Any

VERSION = 1
ANSWERS = ("accepted", "done", "failed")
MAX_FRAME = 64 * 1024
MAX_REASON = 500


class ProtocolError(ValueError):
    """A frame that is not a message of this protocol (the reason goes back as ``refused``)."""


def parse(text: str | bytes) -> dict[str, Any]:
    """The message of one frame (ProtocolError says what was wrong and what is allowed)."""
    if len(text) > MAX_FRAME:
        raise ProtocolError(f"frame of {len(text)} bytes; at most {MAX_FRAME}")
    try:
        message = json.loads(text)
    except ValueError:
        raise ProtocolError("frame is not JSON") from None
    if not isinstance(message, dict) or not isinstance(message.get("type"), str):
        raise ProtocolError('a message is a JSON object with a "type"')
    return message


def answer_fields(message: dict[str, Any]) -> tuple[str, int, int, int, str | None]:
    """(id, session, episode, t, reason) of an accepted/done/failed message, checked."""
    uid, session, step = message.get("id"), message.get("session"), message.get("step")
    if not isinstance(uid, str) or not isinstance(session, int) or not isinstance(step, dict):
        raise ProtocolError('an answer needs "id" (text), "session" (int) and "step" '
                            '({"episode": int, "t": int})')
    episode, t = step.get("episode"), step.get("t")
    if not isinstance(episode, int) or not isinstance(t, int):
        raise ProtocolError('"step" must be {"episode": int, "t": int}')
    reason = message.get("reason")
    if message["type"] == "failed" and (not isinstance(reason, str) or not reason.strip()):
        raise ProtocolError('"failed" needs a "reason" (text)')
    return uid, session, episode, t, None if reason is None else str(reason)[:MAX_REASON]


def dumps(message: dict[str, Any]) -> str:
    """One frame's text."""
    return json.dumps(message, separators=(",", ":"))
