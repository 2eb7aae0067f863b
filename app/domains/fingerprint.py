"""Fingerprints of a domain plugin, stored with every episode and in the export manifest.

``behaviour`` hashes what the learner and the data depend on: the options and feature names, and
along the fixed seeded rollouts (app.domains.rollouts) every state's feasible action keys, goal
rewards and features. ``scene`` hashes the rigged scene file, the looks and the layouts of the
initial states; ``words`` the names table and the goal and summary words of the initial states.
Two installs with equal fingerprints record comparable data; a changed reward changes
``behaviour`` even when nobody bumped VERSION. Pure Python: no MuJoCo.
"""

from __future__ import annotations

import hashlib
import json
import logging
from functools import cache
from typing import Any

import numpy as np

from app.domains import DomainError, get_plugin
from app.domains.common_scene import all_items, scene_xml
from app.domains.plugin import DomainPlugin
from app.domains.rig import RIG_VERSION
from app.domains.rollouts import rollouts
from app.render_version import VERSION as render

__all__ = ["FINGERPRINT_KEYS", "compare", "fingerprint", "warnings_for"]

log = logging.getLogger(__name__)
FINGERPRINT_KEYS = ("behaviour", "scene", "words")


def _digest(parts: Any) -> str:
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _round(values: Any) -> list[float]:
    return [round(float(v), 9) + 0.0 for v in np.ravel(values)]  # + 0.0: no "-0.0"


def behaviour(plugin: DomainPlugin) -> str:
    """Options, feature names, and per rollout state: feasible keys, rewards, features."""
    rules = plugin.rules
    parts: list[Any] = [list(rules.feature_names),
                        {k: _round(w) for k, w in rules.preference_options.items()}]
    for run in rollouts(rules):
        for state, robot, human in run.steps:
            row: list[Any] = [robot, human]
            if not rules.is_complete(state):
                for agent in ("robot", "human"):
                    for a in rules.feasible_actions(state, agent):
                        row.append([a.key, _round([rules.goal_reward(state, agent, a)]),
                                    _round(rules.features(state, agent, a))])
            parts.append(row)
    return _digest(parts)


def scene(plugin: DomainPlugin) -> str:
    """The rigged scene MJCF with its item bodies, the labels and the initial layouts."""
    if plugin.scene is None:
        return ""

    rules, sc = plugin.rules, plugin.scene
    initials = [rules.initial_state(w) for w in rules.initial_state_ids]
    items = all_items([("", tuple(i for s in initials for _, it in s.locations for i in it))])
    looks = {i: sc.look(i) for i in items}
    layouts = [{i: _round(p) for i, p in sc.layout(s).items()} for s in initials]
    return _digest([scene_xml(sc.XML, looks), dict(sc.PLACE_LABELS), list(sc.STACKS),
                    list(sc.TABLE_ROWS), str(getattr(sc, "VERSION", "")), layouts])


def words(plugin: DomainPlugin) -> str:
    """The names table, the option texts and the goal and summary words of the initial states."""
    if plugin.words is None:
        return ""
    rules, w = plugin.rules, plugin.words
    n = w.names
    table = [{k: list(v) for k, v in n.kinds.items()},
             {k: [p.name, p.into, p.out_of, p.heading] for k, p in n.places.items()},
             n.product, list(n.describe_order), dict(n.capacity), sorted(n.counted)]
    rule = next(iter(rules.preference_descriptions.values()), "")
    said = [[w.goal(rules.state_to_dict(s), rule), w.summary(rules.state_to_dict(s))]
            for s in (rules.initial_state(i) for i in rules.initial_state_ids)]
    return _digest([table, dict(rules.preference_descriptions), said, w.preference_heading])


@cache
def fingerprint(plugin: DomainPlugin) -> dict[str, str]:
    """Distribution, version and the three fingerprints of `plugin` (computed once a process)."""
    return {
        "domain": plugin.id, "version": plugin.version,
        "distribution": plugin.distribution or "unpackaged",
        "distribution_version": plugin.distribution_version,
        "behaviour": behaviour(plugin), "scene": scene(plugin), "words": words(plugin),
        "render": f"{render}/rig{RIG_VERSION}",
    }


def compare(recorded: dict[str, Any] | None, plugin: DomainPlugin) -> list[str]:
    """What differs between a recorded fingerprint and the installed plugin's (empty: none)."""
    if not recorded:
        return []
    now = fingerprint(plugin)
    keys = ("version", "distribution_version", *FINGERPRINT_KEYS, "render")
    return [f"{k}: recorded {recorded.get(k)!r}, installed {now[k]!r}"
            for k in keys if k in recorded and recorded.get(k) != now[k]]


def warnings_for(recorded: dict[str, list[dict[str, Any]]]) -> list[str]:
    """One line per recorded domain fingerprint the installed domain no longer matches."""

    lines = []
    for domain, prints in sorted(recorded.items()):
        try:
            plugin = get_plugin(domain)
        except DomainError as error:
            lines.append(f"domain {domain!r} of the recorded data: {str(error).splitlines()[0]}")
            continue
        for recorded_print in prints:
            diff = compare(recorded_print, plugin)
            if diff:
                lines.append(f"domain {domain!r} differs from the one the data were recorded "
                             f"with ({'; '.join(diff)})")
    return lines

