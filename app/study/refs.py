"""Render references of stored states and the participant URLs that show them.

A reference names a state by its episode id and step index (``e12t3``); a moves picture, the
state after a step with its moves marked, is ``e12m3`` (app.study.images reads both).
"""

from __future__ import annotations


def render_ref(episode_id: int, t: int) -> str:
    """The stored reference of a rendered state: episode id and step index."""
    return f"e{episode_id}t{t}"


def image_url(token: str, episode_id: int, t: int) -> str:
    """URL of the state before step `t` of an episode (t = steps done + 1: the pending after)."""
    return f"/s/{token}/img/{render_ref(episode_id, t)}.jpg"


def clip_url(token: str, episode_id: int, t: int) -> str:
    """URL of the clip of the step that led to state `t` (the web layer adds .mp4 or .webp)."""
    return f"/s/{token}/clip/{render_ref(episode_id, t)}"


def moves_image_url(token: str, episode_id: int, t: int) -> str:
    """URL of the state after step `t` with that step's moves marked (app.study.images)."""
    return f"/s/{token}/img/e{episode_id}m{t}.jpg"


def reach_image_url(token: str, task_index: int) -> str:
    """URL of the who-reaches-what picture of the study's task `task_index` (issue 23)."""
    return f"/s/{token}/img/r{task_index}.jpg"


def block_image_url(token: str, block_index: int) -> str:
    """URL of the table block `block_index` of the session's plan starts from."""
    return f"/s/{token}/img/b{block_index}.jpg"
