"""The report's participant flow (CONSORT style): every session in one box, per condition.

sessions → screened out → not completed → bots → excluded → other → analysed, in that order:
a session counts in the first box it fits, so the boxes of a group add up to its sessions
(issue 21 item 9). A group is a session's condition (between subjects) or its condition order
(within subjects, "A → B"); sessions never assigned (consent refused) are "not assigned".
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

STAGES = ("screened_out", "not_completed", "bots", "excluded", "other", "analysed")
STAGE_TITLES = {
    "sessions": "Sessions started",
    "screened_out": "Screened out (consent refused)",
    "not_completed": "Not completed (abandoned or still active)",
    "bots": "Bots (label bot:…, or excluded as a bot)",
    "excluded": "Excluded by an experimenter",
    "other": "Left out for another reason (no labels, another study version)",
    "analysed": "Analysed",
}
NOT_ASSIGNED = "not assigned"


def is_bot(session: dict[str, Any]) -> bool:
    """A bot's session: `implied bots` labels it ``bot:…`` and excludes it as a bot."""
    return (str(session.get("participant_label") or "").startswith("bot:")
            or session.get("exclusion_reason") == "bot")


def group_of(session: dict[str, Any]) -> str:
    """The condition (or the condition order) a session was assigned, else "not assigned"."""
    conditions = [c for c in (session.get("conditions") or []) if c]
    if not conditions:
        return NOT_ASSIGNED
    unique = list(dict.fromkeys(conditions))
    return " → ".join(unique)


def stage_of(session: dict[str, Any], analysed: set[int], include_excluded: bool,
             include_incomplete: bool) -> str:
    """The first box of the flow a session fits (the evaluation's own rules, in order)."""
    if session.get("status") == "screened_out":
        return "screened_out"
    if session.get("status") != "completed" and not include_incomplete:
        return "not_completed"
    if session["session_id"] in analysed:
        return "analysed"
    if is_bot(session) and not include_excluded:
        return "bots"
    if session.get("excluded") and not include_excluded:
        return "excluded"
    return "other"


def flow(sessions: Iterable[dict[str, Any]], analysed: Iterable[int],
         include_excluded: bool = False, include_incomplete: bool = False) -> dict[str, Any]:
    """{"groups": {group: {stage: n, "sessions": n}}, "total": {...}, "stages", "titles"}."""
    kept = set(analysed)
    groups: dict[str, dict[str, int]] = {}
    for s in sessions:
        counts = groups.setdefault(group_of(s), dict.fromkeys(("sessions", *STAGES), 0))
        counts["sessions"] += 1
        counts[stage_of(s, kept, include_excluded, include_incomplete)] += 1
    ordered = dict(sorted(groups.items(), key=lambda kv: (kv[0] == NOT_ASSIGNED, kv[0])))
    total = {k: sum(g[k] for g in ordered.values()) for k in ("sessions", *STAGES)}
    return {"groups": ordered, "total": total, "stages": list(STAGES), "titles": STAGE_TITLES}
