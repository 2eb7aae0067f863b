"""Evaluation traces rebuilt from an export's tables (a directory read back, or the database).

One Trace per (session, block): the recorded steps as feedback sets, with the server's live
beliefs; the sessions left out (excluded, not completed) are listed with why.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from app.domains import get_domain
from app.evaluation.traces import Trace
from app.learning.evidence import options_for, step_evidence


def left_out(tables: dict[str, list[dict[str, Any]]], include_excluded: bool = False,
             include_incomplete: bool = False) -> list[dict[str, Any]]:
    """The sessions `traces_from_tables` leaves out, each with why (the report lists them)."""
    out = []
    for s in tables["sessions"]:
        if s["excluded"] and not include_excluded:
            reason = f"excluded ({s.get('exclusion_reason') or 'no reason given'})"
        elif s["status"] != "completed" and not include_incomplete:
            reason = (f"not completed (status {s['status']}, on the {s['page_kind']} page, "
                      f"last active {s['last_activity']})")
        else:
            continue
        out.append({"session_id": s["session_id"], "participant": str(s["participant_id"]),
                    "reason": reason})
    return out


def traces_from_tables(
    tables: dict[str, list[dict[str, Any]]], include_excluded: bool = False,
    include_practice: bool = False, include_incomplete: bool = False,
) -> list[Trace]:
    """One Trace per (session, block): the recorded steps rebuilt as feedback sets.

    Only completed sessions count unless `include_incomplete` (an abandoned session would pin
    the earliest completion step); excluded ones only with `include_excluded` (`left_out`).

    The robot's set carries the explicit feedback (None when none was given), the human's set is
    always accepted (implicit), and both carry the participant's labels of unchosen actions.
    Live metrics (the server's belief after each update) go into ``Trace.live``, with ``refs``:
    the (step_id, agent) of every Options.
    """
    sessions = {s["session_id"]: s for s in tables["sessions"]}
    feedback = {f["step_id"]: f["accepted"] for f in tables["explicit_feedback"]}
    labels: dict[tuple[int, str], dict[str, bool]] = defaultdict(dict)
    for lab in tables["labels"]:  # `accepted` in exports written before issue 21
        answer = lab["acceptable"] if "acceptable" in lab else lab["accepted"]
        labels[(lab["step_id"], lab["agent"])][lab["action_key"]] = bool(answer)
    episodes = {e["episode_id"]: e for e in tables["episodes"]}
    live = _live(tables)
    blocks: dict[tuple[int, int], list[tuple[dict, dict]]] = defaultdict(list)
    for step in sorted(tables["steps"], key=lambda s: (s["session_id"], s["n"])):
        ep = episodes[step["episode_id"]]
        if ep["practice"] and not include_practice:
            continue
        blocks[(step["session_id"], ep["block_index"])].append((ep, step))
    per_task: dict[tuple[str, str], int] = defaultdict(int)
    for (sid, _block), rows in blocks.items():
        per_task[(str(sessions[sid]["participant_id"]), rows[0][0]["domain"])] += 1
    traces = []
    for (sid, block), rows in sorted(blocks.items()):
        sess = sessions[sid]
        if sess["excluded"] and not include_excluded:
            continue
        if sess["status"] != "completed" and not include_incomplete:
            continue
        ep0 = rows[0][0]
        dom = get_domain(ep0["domain"])
        history, steps, step_ids = [], [], []
        for _ep, step in rows:
            state = dom.state_from_dict(step["state_before"])
            for agent, chosen, direct in step_evidence(
                step["robot_action"], feedback.get(step["step_id"]), step["human_action"]
            ):
                history.append(options_for(dom, state, agent, step["t"], chosen, direct,
                                           labels.get((step["step_id"], agent))))
                steps.append(int(step["n"]))
                step_ids.append((int(step["step_id"]), agent))
        pid = str(sess["participant_id"])
        if per_task[(pid, ep0["domain"])] > 1:  # Study B: one task under two conditions
            pid = f"{pid}/b{block}"
        traces.append(Trace(
            participant=pid, task=ep0["domain"],
            w_true=np.asarray(ep0["true_weights"], float), history=tuple(history),
            steps=tuple(steps), seed=int(ep0["seed"]), condition=ep0["condition"],
            live={**live.get((sid, block), {}), "session_id": sid, "block_index": block,
                  "implication": ep0["implication"], "refs": step_ids},
        ))
    return traces


def _live(tables: dict[str, list[dict[str, Any]]]) -> dict[tuple[int, int], dict]:
    """Per (session, block): block step n -> the server's estimate after the update at n."""
    step_n = {s["step_id"]: s["n"] for s in tables["steps"]}
    updates = {u["update_id"]: u for u in tables["updates"]}
    out: dict[tuple[int, int], dict] = defaultdict(lambda: {"estimates": {}, "config": None})
    for b in tables["belief_snapshots"]:
        if b["phase"] != "after" or b["update_id"] not in updates:
            continue
        u = updates[b["update_id"]]
        entry = out[(b["session_id"], b["block_index"])]
        entry["estimates"][int(step_n[u["step_id"]])] = b["estimate"]
        entry["config"] = u["config"]
    return dict(out)
