"""Which study versions an evaluation pools, and whether their analysed settings agree
(`app.study.versions`): the report states every version and its hashes (issue 21)."""

from __future__ import annotations

from collections import Counter
from typing import Any

from app.study.versions import analysed_settings, differences, settings_hash


def summary(study_versions: list[dict[str, Any]], session_versions: dict[int, int],
            analysed: set[int]) -> list[dict[str, Any]]:
    """Per study version of the analysed sessions: ids, hashes, load time, sessions analysed
    (`session_versions`: session id -> its study version id)."""
    counts = Counter(session_versions[s] for s in analysed if s in session_versions)
    out = []
    for v in study_versions:
        if not counts.get(v["study_version_id"]):
            continue
        settings = analysed_settings(v["source"])
        out.append({"study_version_id": v["study_version_id"], "study_id": v["study_id"],
                    "content_hash": v["content_hash"], "analysed_hash": settings_hash(settings),
                    "created_at": str(v["created_at"]), "sessions": counts[v["study_version_id"]],
                    "settings": settings})
    return out


def pooling_error(versions: list[dict[str, Any]]) -> str | None:
    """Why these versions must not be pooled silently (None when their analysed settings agree)."""
    if len({v["analysed_hash"] for v in versions}) < 2:
        return None
    listed = "; ".join(f"version {v['study_version_id']} (config {v['content_hash'][:12]}, "
                       f"{v['sessions']} sessions)" for v in versions)
    changed = ", ".join(differences([v["settings"] for v in versions]))
    return (f"the sessions ran study versions whose analysed settings differ: {listed}; "
            f"changed: {changed}. Evaluate one version (--study-version ID), or pass "
            "--pool-versions to pool them anyway (the report then says so)")


def public(versions: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The versions as the report states them (without the settings themselves)."""
    return [{k: v for k, v in ver.items() if k != "settings"} for ver in versions]
