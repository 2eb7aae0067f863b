"""Checks of the words layer: every place and item named, no internal key shown, goal consistent."""

from __future__ import annotations

import re
from collections.abc import Iterator

from app.conformance.report import SKIP, Finding
from app.conformance.rules import Rollout, _finding, show
from app.domains.names import kind_of
from app.domains.plugin import DomainPlugin
from app.study.wording import action_text, state_text

__all__ = ["check_words", "internal_words"]

# Key syntax a participant never reads: ``_``, upper-case verbs, numbers glued to a word.
_KEY = re.compile(r"_|\b(?:PICK|PUT|PLACE|WAIT)\b|[A-Za-z]\d")


def internal_words(plugin: DomainPlugin, text: str) -> list[str]:
    """Internal keys in `text`: key syntax, and location ids their own display name lacks."""
    found = [m.group(0) for m in _KEY.finditer(text)]
    names = plugin.words.names if plugin.words else None
    for loc, place in (names.places.items() if names else ()):
        word = rf"(?i)\b{re.escape(loc)}\b"
        if not re.search(word, place.name) and re.search(word, text):
            found.append(loc)
    return found


def check_words(plugin: DomainPlugin, runs: list[Rollout]) -> Iterator[Finding]:
    """Names for every location and kind reached, clean distinct action texts, goal words."""
    g = "words"
    if plugin.words is None:
        yield Finding(g, "words layer", SKIP, "no words layer: simulation and replay only; a "
                      "study serving participants is refused at load")
        return

    rules, words = plugin.rules, plugin.words
    names = words.names
    states = [s for run in runs for s, _, _ in run.steps]

    def named() -> str | None:
        for state in states:
            for loc, items in state.locations:
                if loc not in names.places:
                    return f"no name for location {loc!r} (in {show(rules, state)})"
                missing = sorted({kind_of(i) for i in items} - set(names.kinds))
                if missing:
                    return f"no name for item kind(s) {missing} (in {show(rules, state)})"
        return None

    def actions() -> str | None:
        for state in states[::3]:
            if rules.is_complete(state):
                continue
            for agent in ("robot", "human"):
                texts: dict[str, str] = {}
                for a in rules.feasible_actions(state, agent):
                    text = action_text(rules.NAME, a.key)
                    bad = internal_words(plugin, text)
                    if bad:
                        return f"{agent} {a.key!r} reads {text!r}: internal {bad}"
                    if text in texts:
                        return f"{agent} {a.key!r} and {texts[text]!r} both read {text!r} in " \
                               f"{show(rules, state)}"
                    texts[text] = a.key
        return None

    def described() -> str | None:
        for state in states[::5]:
            text = state_text(rules.NAME, rules.state_to_dict(state))
            bad = internal_words(plugin, text)
            if bad:
                return f"the state in words shows {bad}: {text!r}"
        return None

    def goal() -> str | None:
        rule = next(iter(rules.preference_descriptions.values()), "")
        for run in runs:
            for state, _, _ in run.steps:
                data = rules.state_to_dict(state)
                panel = words.goal(data, rule)
                missing = {"text", "rows", "done", "total", "progress"} - set(panel)
                if missing:
                    return f"goal() lacks {sorted(missing)}"
                complete = rules.is_complete(state)
                if complete and panel["done"] != panel["total"]:
                    return f"complete but the panel says {panel['done']} of {panel['total']} " \
                           f"({show(rules, state)})"
                if state is run.steps[0][0] and not complete and panel["done"] >= panel["total"]:
                    return f"an initial state, but the panel says {panel['done']} of " \
                           f"{panel['total']} done"
                for text in (panel["text"], panel["progress"], *(r["text"] for r in panel["rows"])):
                    if internal_words(plugin, text):
                        return f"the goal reads {text!r}: internal {internal_words(plugin, text)}"
        return None

    def summary() -> str | None:
        for run in runs:
            text = words.summary(rules.state_to_dict(run.steps[-1][0]))
            if not isinstance(text, str) or not text.strip() or internal_words(plugin, text):
                return f"the round summary reads {text!r}"
        return None

    yield _finding(g, "a name for every location and item kind reached", named)
    yield _finding(g, "action texts: no internal words, distinct per agent and state", actions)
    yield _finding(g, "the state in words shows no internal words", described)
    yield _finding(g, "panel goal: complete states are done, initial ones are not", goal)
    yield _finding(g, "round summaries are plain words", summary)
