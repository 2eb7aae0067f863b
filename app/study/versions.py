"""A study version's analysed settings: what must agree for sessions of two versions to pool.

A study file edited mid-study (a 1–7 scale made 1–8, another initial state, a learner setting)
starts a new version; pooling sessions of versions whose analysed settings differ mixes two
protocols (issue 21). The analysed settings are the config without what only shows or operates
the study (texts, codes, recruitment, balancing windows): `PRESENTATIONAL`. Survey questions
count whole (wording, type, choices, bounds): a reworded question is another measure.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from typing import Any

# top-level keys that do not change what is measured or how it is analysed
PRESENTATIONAL = frozenset({
    "title", "consent_version", "consent_text", "instructions_title", "instructions_text",
    "quiz", "motion", "reservation_minutes", "rebalance_excluded", "bots_occupy_cells",
    "completion_code", "completion_redirect", "prolific", "experimenters",
})
# texts inside lists of specs (conditions, tasks) and the practice task
_NESTED_TEXTS = {"conditions": ("intro_title", "intro_text"), "tasks": ("title",),
                 "practice": ("title", "text", "preference_text")}


def analysed(config: dict[str, Any]) -> dict[str, Any]:
    """The analysed part of a config (its JSON form) : `PRESENTATIONAL` and nested texts out."""
    kept = {k: v for k, v in config.items() if k not in PRESENTATIONAL}
    for key, texts in _NESTED_TEXTS.items():
        value = kept.get(key)
        if isinstance(value, list):
            kept[key] = [{k: v for k, v in item.items() if k not in texts} for item in value]
        elif isinstance(value, dict):
            kept[key] = {k: v for k, v in value.items() if k not in texts}
    return kept


def analysed_settings(source: str) -> dict[str, Any]:
    """The analysed part of a study file's text (validated with defaults filled in when the
    current schema reads it, else as written)."""
    # deferred: loads scipy
    from app.study.config import parse_study

    try:
        config = parse_study(source).model_dump(mode="json")
    except ValueError:  # an older file the current schema refuses: compare it as written
        config = tomllib.loads(source)
    return analysed(config)


def settings_hash(settings: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of analysed settings."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()


def differences(settings: list[dict[str, Any]]) -> list[str]:
    """The top-level keys whose values differ between these analysed settings."""
    keys = sorted({k for s in settings for k in s})
    return [k for k in keys if len({json.dumps(s.get(k), sort_keys=True) for s in settings}) > 1]
