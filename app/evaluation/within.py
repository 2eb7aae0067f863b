"""Section 5.2 on a recorded within-subjects online study (Study B, browser or lab).

Each participant played the task under every condition (one block each, the belief reset
between them, the order counterbalanced). From the server's stored beliefs (`live.trace_curves`)
and the recorded steps, per participant and condition at the earliest shared completion step:

* ``l2``: ‖ŵ − w_true‖ of the live belief (Table "online learning performance");
* ``conflict``: the rollout conflict proportion of that belief (section 5.1's definition);
* ``rational``: the share of the robot's executed actions (steps ≤ the evaluation step) that
  are an argmax of the combined reward R_goal + γ w_true·φ_R (appendix, "Reward function");
* ``explicit``: the number of explicit feedback instances given (whole block);
* ``steps``: the block's recorded steps (the interaction steps to completion).

Test (the paper's "linear mixed-effects analyses"), per task and metric:
metric ~ 1 + condition + order + (1 | participant), REML; condition treatment-coded against
Fixed-Rule, order = 1 for the condition played second (counterbalancing as a covariate). Only
participants with a value under every condition enter the test; the others are listed.

Per trial (Study B: two pizzas per condition, the same recipes under both conditions): a block's
trials are its episodes in order (a trial starts where the within-episode step `Options.t` falls
back). Per task, condition and trial k, over the same participants: the live L2 error at trial
k's earliest completion step (the shortest trial k among the task's blocks, counted from the
trial's first step) and the rational rate of the robot's actions in trial k up to that step,
mean ± SE with N (`summarise(...)["tasks"][task]["trials"]`, the report's per-trial figure).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from app.evaluation.stats import mean_se, mixedlm_fit
from app.evaluation.traces import Trace

METRICS = ("l2", "conflict", "rational", "explicit", "steps")
REFERENCE = "fixed"
TOLERANCE = 1e-9


def base_participant(trace: Trace) -> str:
    """The person behind a block's trace (the reader names Study B blocks ``<pid>/b<block>``)."""
    return trace.participant.split("/b")[0]


def rational_rate(trace: Trace, upto: int, gamma: float, since: int = 0) -> float:
    """Share of robot steps in `since`..`upto` whose action maximises R_goal + γ w_true·φ_R."""
    robot = [(o, n) for o, n in zip(trace.history, trace.steps, strict=True)
             if o.collaborator == "robot" and since <= n <= upto]
    if not robot:
        return float("nan")
    hits = [(o.r_goal + gamma * o.phi @ trace.w_true)[o.chosen] >=
            np.max(o.r_goal + gamma * o.phi @ trace.w_true) - TOLERANCE for o, _ in robot]
    return float(np.mean(hits))


def explicit_count(trace: Trace) -> int:
    """Explicit feedback instances of the block (robot steps with a good/bad answer)."""
    return sum(1 for o in trace.history if o.collaborator == "robot" and o.direct is not None)


def rows_of(traces: list[Trace], live_curves: list[dict], gamma: float) -> list[dict]:
    """One row per (participant, task, condition) with every metric and the condition order."""
    curves = {(c["participant"], c["task"]): c for c in live_curves}
    blocks: dict[tuple[str, str], list[int]] = defaultdict(list)
    for t in traces:
        blocks[(base_participant(t), t.task)].append(int(t.live.get("block_index", 0)))
    rows = []
    for t in traces:
        curve = curves.get((t.participant, t.task))
        if curve is None:
            continue
        step = int(curve["eval_step"])
        person = base_participant(t)
        cfg_gamma = float((t.live.get("config") or {}).get("gamma", gamma))
        order = sorted(blocks[(person, t.task)]).index(int(t.live.get("block_index", 0)))
        rows.append({
            "participant": person, "task": t.task, "condition": t.condition,
            "implication": curve["implication"], "order": order, "eval_step": step,
            "l2": float(curve["l2"][step]) if step < len(curve["l2"]) else float("nan"),
            "conflict": float(curve["conflict"][-1]),
            "rational": rational_rate(t, step, cfg_gamma),
            "explicit": float(explicit_count(t)), "steps": float(t.n_steps),
        })
    return rows


def trial_spans(trace: Trace) -> list[tuple[int, int]]:
    """The block's trials (episodes) in order as (first, last) task-level steps: a new trial
    starts where the within-episode step index falls back."""
    spans: list[list[int]] = []
    previous = None
    for o, n in zip(trace.history, trace.steps, strict=True):
        if previous is None or o.t < previous:
            spans.append([n, n])
        spans[-1][1] = max(spans[-1][1], n)
        previous = o.t
    return [(a, b) for a, b in spans]


def trial_rows(traces: list[Trace], live_curves: list[dict], gamma: float) -> list[dict]:
    """One row per (participant, task, condition, trial): the live L2 at the trial's earliest
    completion step (within the trial) and the rational rate of its robot actions up to it."""
    curves = {(c["participant"], c["task"]): c for c in live_curves}
    live = [t for t in traces if (t.participant, t.task) in curves]
    shortest: dict[tuple[str, int], int] = {}
    for t in live:
        for k, (first, last) in enumerate(trial_spans(t)):
            key = (t.task, k)
            shortest[key] = min(shortest.get(key, last - first), last - first)
    rows = []
    for t in live:
        curve = curves[(t.participant, t.task)]
        cfg_gamma = float((t.live.get("config") or {}).get("gamma", gamma))
        for k, (first, _last) in enumerate(trial_spans(t)):
            local = shortest[(t.task, k)]
            step = first + local
            rows.append({
                "participant": base_participant(t), "task": t.task, "condition": t.condition,
                "implication": curve["implication"], "trial": k + 1, "eval_step": local,
                "l2": float(curve["l2"][step]) if step < len(curve["l2"]) else float("nan"),
                "rational": rational_rate(t, step, cfg_gamma, since=first),
            })
    return rows


TRIAL_METRICS = ("l2", "rational")


def trial_summary(rows: list[dict], people: list[str]) -> dict:
    """Per condition and trial, over `people`: the trial's eval step, N and mean ± SE."""
    out: dict = {}
    for r in rows:
        if r["participant"] not in people:
            continue
        cell = out.setdefault(r["condition"], {}).setdefault(str(r["trial"]), {
            "trial": r["trial"], "implication": r["implication"], "eval_step": r["eval_step"],
            "values": {m: [] for m in TRIAL_METRICS}})
        for m in TRIAL_METRICS:
            cell["values"][m].append(r[m])
    for trials in out.values():
        for cell in trials.values():
            values = cell.pop("values")
            for m in TRIAL_METRICS:
                finite = [v for v in values[m] if np.isfinite(v)]
                cell[m] = {**dict(zip(("mean", "se"), mean_se(finite), strict=True)),
                           "n": len(finite)}
    return {c: dict(sorted(t.items(), key=lambda kv: int(kv[0]))) for c, t in sorted(out.items())}


def is_within(rows: list[dict]) -> bool:
    """Whether some participant has rows under two conditions of one task."""
    seen: dict[tuple[str, str], set[str]] = defaultdict(set)
    for r in rows:
        seen[(r["participant"], r["task"])].add(r["condition"])
    return any(len(c) > 1 for c in seen.values())


def test(rows: list[dict], metric: str, reference: str) -> dict:
    """metric ~ 1 + condition + order + (1 | participant), REML (`stats.mixedlm_fit`)."""
    rows = [r for r in rows if np.isfinite(r[metric])]
    others = sorted({r["condition"] for r in rows} - {reference})
    names = ["intercept", *[f"{c} vs {reference}" for c in others], "second in order"]
    exog = np.column_stack([np.ones(len(rows)),
                            *[[1.0 if r["condition"] == c else 0.0 for r in rows]
                              for c in others],
                            [float(r["order"]) for r in rows]]) if rows else np.zeros((0, 1))
    if not rows or not others:
        return {"model": "", "fit": None}
    fit = mixedlm_fit(np.array([r[metric] for r in rows]), exog, names,
                      np.array([r["participant"] for r in rows]))
    return {"model": f"{metric} ~ 1 + condition + order + (1 | participant), MixedLM REML",
            "fit": fit}


def summarise(traces: list[Trace], live_curves: list[dict], gamma: float) -> dict:
    """Per task: N, who lacks a condition, per condition mean ± SE of each metric, the tests."""
    rows = rows_of(traces, live_curves, gamma)
    if not is_within(rows):
        return {}
    per_trial = trial_rows(traces, live_curves, gamma)
    out: dict = {"metrics": list(METRICS), "tasks": {}}
    for task in sorted({r["task"] for r in rows}):
        task_rows = [r for r in rows if r["task"] == task]
        conditions = sorted({r["condition"] for r in task_rows})
        by_person: dict[str, set[str]] = defaultdict(set)
        for r in task_rows:
            by_person[r["participant"]].add(r["condition"])
        complete = sorted(p for p, c in by_person.items() if len(c) == len(conditions))
        used = [r for r in task_rows if r["participant"] in complete]
        implications = {r["condition"]: r["implication"] for r in task_rows}
        reference = next((c for c, i in implications.items() if i == REFERENCE), conditions[0])
        out["tasks"][task] = {
            "n": len(complete), "eval_step": used[0]["eval_step"] if used else None,
            "without_every_condition": sorted(set(by_person) - set(complete)),
            "reference": reference,
            "conditions": {c: {"implication": implications[c], **{
                m: dict(zip(("mean", "se"), mean_se(
                    [r[m] for r in used if r["condition"] == c]), strict=True))
                for m in METRICS}} for c in conditions},
            "tests": {m: test(used, m, reference) for m in METRICS},
            "rows": used,
            "trials": trial_summary([r for r in per_trial if r["task"] == task], complete),
            "trial_metrics": list(TRIAL_METRICS),
        }
    return out
