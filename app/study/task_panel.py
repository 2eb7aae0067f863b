"""What the task panel and the round summaries say (issue 11): goal, preference, where one is.

Pure functions of a domain and a stored state dict, so the page contexts (app.study.pages) stay
small and the wording is tested without a database.
"""

from __future__ import annotations

from typing import Any

from app.domains import get_plugin
from app.domains.plugin import Words


def option_label(key: str) -> str:
    """The option's key as participants see it before its words ("A"), or "" for a key that is
    an identifier ("heavy_first"): option keys need not be letters (issue 22)."""
    return key if len(key) <= 2 and key.isalnum() else ""


def task_panel(dom: Any, state: dict[str, Any], *, title: str, option: str | None,
               practice_text: str, reused: bool) -> dict[str, Any]:
    """The panel's goal and preference for an episode of `dom` in `state`."""
    if option is not None:
        preference = {"key": option, "label": option_label(option),
                      "text": dom.preference_descriptions[option],
                      "reused": reused}
    else:
        preference = {"key": None, "text": practice_text, "reused": False} if practice_text \
            else None
    return {"title": title, "goal": goal(dom, state, preference), "preference": preference}


def goal(dom: Any, state: dict[str, Any], preference: dict[str, Any] | None) -> dict[str, Any]:
    """The domain's goal words for `state` (its plugin's words layer) plus the panel's heading."""
    words = _words(dom)
    rule = preference["text"] if preference else ""
    return {**words.goal(state, rule), "preference_heading": words.preference_heading}


def round_summary(dom: Any, state: dict[str, Any], *, number: int, steps: int, cut_off: bool,
                  max_steps: int) -> dict[str, Any]:
    """What one finished round made, how many steps it took, whether the step cap ended it."""
    return {"number": number, "steps": steps, "cut_off": cut_off, "max_steps": max_steps,
            "made": _words(dom).summary(state)}


def _words(dom: Any) -> Words:
    """The words layer of `dom`'s plugin (studies are refused at load without one)."""
    return get_plugin(dom.NAME).require("words", why="the task panel's goal").words
