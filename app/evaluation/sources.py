"""Where traces come from: a study in the database, an export directory, a simulated cohort."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from app.domains import get_domain
from app.evaluation.from_tables import left_out, traces_from_tables
from app.evaluation.traces import Trace
from app.export import tables
from app.learning.simulate import episode_history, episode_seed


def from_cohort(cohort: Any) -> list[Trace]:
    """Traces of a simulated cohort (`app.learning.simulate.Cohort`), one per participant."""
    # deferred: loads httpx
    from app.learning.llm import goal_text

    dom = get_domain(cohort.domain)
    traces = []
    for p in cohort.participants:
        history, steps, n = [], [], 0
        for ep in p.episodes:
            options = episode_history(dom, ep)
            for i, o in enumerate(options):
                history.append(o)
                steps.append(n + i // 2)  # two feedback sets (robot, human) per step
            n += len(ep.steps)
        traces.append(Trace(
            participant=f"p{p.participant}", task=cohort.domain,
            w_true=np.asarray(p.w_true, float), history=tuple(history), steps=tuple(steps),
            seed=episode_seed(cohort.seed, p.participant, 0),
            condition=str(cohort.config.get("implication", "")),
            goals=tuple(goal_text(dom, dom.initial_state(ep.initial_state)) for ep in p.episodes),
        ))
    return traces


@dataclass(frozen=True)
class Loaded:
    """Recorded traces and the sessions left out of them, with why."""

    traces: list[Trace]
    left_out: list[dict[str, Any]] = field(default_factory=list)
    study_versions: list[dict[str, Any]] = field(default_factory=list)  # the study_versions rows
    session_versions: dict[int, int] = field(default_factory=dict)  # session id -> version id
    sessions: list[dict[str, Any]] = field(default_factory=list)  # every session (the flow)
    snapshot_at: str | None = None  # UTC time of the data: the database snapshot, the export


# what the evaluation reads of an export (not the derived labels, offered actions or events)
EVALUATED_TABLES = ("sessions", "episodes", "steps", "explicit_feedback", "labels", "updates",
                    "belief_snapshots", "study_versions")


# what the report's participant flow reads of each session (app.evaluation.flow)
FLOW_FIELDS = ("session_id", "status", "participant_label", "excluded", "exclusion_reason",
               "conditions")


def _loaded(data: dict[str, list[dict[str, Any]]], include_excluded: bool,
            include_incomplete: bool, snapshot_at: str | None) -> Loaded:
    traces = traces_from_tables(data, include_excluded=include_excluded,
                                include_incomplete=include_incomplete)
    return Loaded(with_goals(traces, data), left_out(data, include_excluded, include_incomplete),
                  list(data.get("study_versions") or []),
                  {s["session_id"]: s["study_version_id"] for s in data["sessions"]},
                  [{k: s.get(k) for k in FLOW_FIELDS} for s in data["sessions"]], snapshot_at)


def export(directory: Path, include_excluded: bool = False,
           include_incomplete: bool = False) -> Loaded:
    """Traces of an export directory written by `implied export`, and who was left out."""
    # deferred: loads sqlalchemy
    from app.export.reader import read_export

    manifest = Path(directory) / "manifest.json"
    written = json.loads(manifest.read_text()).get("created_at") if manifest.is_file() else None
    return _loaded(read_export(directory), include_excluded, include_incomplete, written)


def database(db: Any, study_id: str, include_excluded: bool = False,
             include_incomplete: bool = False) -> Loaded:
    """Traces of a study straight from the database (the tables an export writes)."""
    at = datetime.now(UTC).isoformat(timespec="seconds")  # the snapshot: its first read, now
    data = tables.build(db, study_id, names=EVALUATED_TABLES)
    return _loaded(data, include_excluded, include_incomplete, at)


def with_goals(traces: list[Trace], tables: dict[str, list[dict[str, Any]]]) -> list[Trace]:
    """Each trace with the LLM prompts' goal text of its recorded episodes, in block order."""
    # deferred: loads httpx
    from app.learning.llm import goal_text

    stepped = {s["episode_id"] for s in tables["steps"]}
    out = []
    for t in traces:
        key = (t.live.get("session_id"), t.live.get("block_index"))
        eps = sorted(
            (e for e in tables["episodes"]
             if (e["session_id"], e["block_index"]) == key and not e["practice"]
             and e["episode_id"] in stepped),
            key=lambda e: e["episode_index"],
        )
        dom = get_domain(t.task)
        goals = tuple(goal_text(dom, dom.state_from_dict(e["initial_state"])) for e in eps)
        out.append(replace(t, goals=goals))
    return out
