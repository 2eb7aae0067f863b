"""Section 3 of the paper on the recorded study itself: Human-Implication vs Fixed-Rule live.

The beliefs are the ones the server stored while the participant played (the "after" belief
snapshot of each update, `Trace.live["estimates"]`), not a replay. Per task and condition: the
L2 error ‖ŵ_n − w_true‖ at every block step n and the rollout conflict proportion at up to
`CONFLICT_POINTS` steps (each costs a rollout from every initial state) always including the
evaluation step (the earliest task-completion step, as in section 5.1).

Test (the paper's "linear mixed-effects analyses"): Study A is between subjects, so a
participant has one value per task at the evaluation step; a random intercept per participant is
only identified across the two tasks. The model is, over both tasks,
metric ~ 0 + task + task:condition + (1 | participant) (REML), condition treatment-coded
against Fixed-Rule; the task:condition coefficient is each task's Human-Implication effect.
With a single task no participant has two values and the random intercept is not identified:
the test is then ordinary least squares, metric ~ condition, and the report says so.
"""

from __future__ import annotations

import numpy as np

from app.domains import get_domain
from app.evaluation.stats import mean_se, mixedlm_fit, ols_fit
from app.evaluation.traces import Trace, by_task, earliest_completion_step
from app.learning import metrics

CONFLICT_POINTS = 8
REFERENCE = "fixed"  # implication of the reference condition (Fixed-Rule)


def conflict_steps(eval_step: int, points: int = CONFLICT_POINTS) -> list[int]:
    """Block steps where conflict is computed: evenly spaced from 0, ending at `eval_step`."""
    return sorted({int(round(x)) for x in np.linspace(0, eval_step, min(points, eval_step + 1))})


def l2_curve(trace: Trace) -> np.ndarray:
    """‖ŵ_n − w_true‖ of the stored belief after the update at each block step (nan if none)."""
    estimates = trace.live.get("estimates", {})
    out = np.full(trace.n_steps, np.nan)
    for n, est in estimates.items():
        if int(n) < trace.n_steps:
            out[int(n)] = metrics.l2_error(np.asarray(est, float), trace.w_true)
    return out


def conflict_curve(trace: Trace, steps: list[int], gamma: float) -> np.ndarray:
    """Conflict proportion of the stored belief at each of `steps` (nan where none stored)."""
    dom = get_domain(trace.task)
    estimates = trace.live.get("estimates", {})
    return np.array([
        metrics.conflict_proportion(dom, np.asarray(estimates[n], float), trace.w_true, gamma)
        if n in estimates else np.nan for n in steps])


def has_live(trace: Trace) -> bool:
    """Whether the trace carries the server's stored beliefs (recorded, not simulated)."""
    return bool(trace.live.get("estimates"))


def _gamma(trace: Trace, default: float) -> float:
    return float((trace.live.get("config") or {}).get("gamma", default))


def eval_steps(traces: list[Trace]) -> dict[str, int]:
    """Per task, the earliest completion step over the traces with live beliefs."""
    return {task: earliest_completion_step(ts)
            for task, ts in by_task([t for t in traces if has_live(t)]).items()}


def trace_curves(trace: Trace, eval_step: int, gamma: float) -> dict:
    """One live trace's condition, L2 curve and conflict at `conflict_steps` (one job)."""
    points = conflict_steps(eval_step)
    return {
        "participant": trace.participant, "task": trace.task, "condition": trace.condition,
        "implication": trace.live.get("implication", ""), "eval_step": eval_step,
        "l2": l2_curve(trace), "conflict_steps": points,
        "conflict": conflict_curve(trace, points, _gamma(trace, gamma)),
    }


def summarise(rows: list[dict]) -> dict:
    """Per task and condition: N, participants, curves (mean ± SE per step) and the LME."""
    tasks: dict[str, dict] = {}
    for r in rows:
        task = tasks.setdefault(r["task"], {"step": r["eval_step"], "conditions": {},
                                            "conflict_steps": r["conflict_steps"]})
        cond = task["conditions"].setdefault(r["condition"], {
            "implication": r["implication"], "participants": [], "l2_rows": [],
            "conflict_rows": []})
        cond["participants"].append(r["participant"])
        cond["l2_rows"].append(r["l2"])
        cond["conflict_rows"].append(r["conflict"])
    for task in tasks.values():
        step = task["step"]
        for cond in task["conditions"].values():
            l2 = cond.pop("l2_rows")
            conflict = cond.pop("conflict_rows")
            cond["n"] = len(cond["participants"])
            cond["l2_curve"] = _mean_se_rows(l2, step + 1)
            cond["conflict_curve"] = _mean_se_rows(conflict, len(task["conflict_steps"]))
            cond["at_eval"] = {
                "l2": dict(zip(("mean", "se"), mean_se([r[step] for r in l2]), strict=True)),
                "conflict": dict(zip(("mean", "se"), mean_se([r[-1] for r in conflict]),
                                     strict=True)),
            }
            cond["values"] = {"l2": [float(r[step]) for r in l2],
                              "conflict": [float(r[-1]) for r in conflict]}
    return {"tasks": tasks, "tests": {m: lme(tasks, m) for m in ("l2", "conflict")}}


def _mean_se_rows(rows: list[np.ndarray], n: int) -> dict[str, list[float]]:
    mat = np.full((len(rows), n), np.nan)
    for i, r in enumerate(rows):
        mat[i, : min(n, len(r))] = np.asarray(r, float)[:n]
    cols = [mean_se(mat[:, j]) for j in range(n)]
    return {"mean": [c[0] for c in cols], "se": [c[1] for c in cols]}


def _reference(conditions: dict[str, dict]) -> str:
    fixed = [name for name, c in conditions.items() if c["implication"] == REFERENCE]
    return fixed[0] if fixed else sorted(conditions)[0]


def lme(tasks: dict[str, dict], metric: str) -> dict:
    """metric ~ 0 + task + task:condition + (1 | participant) at each task's evaluation step.

    A condition may carry ``strata`` (one label per participant, e.g. the preference option of a
    design that balances preferences within arm, `app.evaluation.power`): the model then adds
    task:stratum fixed effects (first level per task as reference), the stratified analysis.
    """
    rows = []  # (task, condition, participant, value, stratum)
    refs = {}
    for name, task in tasks.items():
        refs[name] = _reference(task["conditions"])
        for cond_name, cond in task["conditions"].items():
            strata = cond.get("strata") or [None] * len(cond["participants"])
            for p, v, st in zip(cond["participants"], cond["values"][metric], strata,
                                strict=True):
                if np.isfinite(v):
                    rows.append((name, cond_name, p, v, st))
    terms, cols = [], []
    names = sorted(tasks)
    for task in names:
        terms.append(f"{task}: intercept ({refs[task]})")
        cols.append([1.0 if r[0] == task else 0.0 for r in rows])
    contrasts = {}
    for task in names:
        for cond in sorted(tasks[task]["conditions"]):
            if cond == refs[task]:
                continue
            term = f"{task}: {cond} vs {refs[task]}"
            terms.append(term)
            cols.append([1.0 if (r[0], r[1]) == (task, cond) else 0.0 for r in rows])
            contrasts[term] = (task, cond)
    for task in names:  # the stratified design's strata (none in a recorded study)
        levels = sorted({r[4] for r in rows if r[0] == task and r[4] is not None})
        for level in levels[1:]:
            terms.append(f"{task}: stratum {level}")
            cols.append([1.0 if (r[0], r[4]) == (task, level) else 0.0 for r in rows])
    if not rows or not contrasts:
        return {"model": "", "fit": None, "contrasts": {}}
    endog, exog = np.array([r[3] for r in rows]), np.column_stack(cols)
    groups = [r[2] for r in rows]
    if len(set(groups)) < len(groups):  # someone has values on both tasks
        fit = mixedlm_fit(endog, exog, terms, np.array(groups))
        model = f"{metric} ~ 0 + task + task:condition + (1 | participant), MixedLM REML"
    else:
        fit = ols_fit(endog, exog, terms)
        model = (f"{metric} ~ 0 + task + task:condition, OLS (one value per participant: "
                 "no random intercept can be estimated)")
    if any(r[4] is not None for r in rows):
        model = model.replace("task:condition", "task:condition + task:stratum", 1)
    return {"model": model, "fit": fit, "reference": refs,
            "contrasts": {t: {"task": task, "condition": cond, **fit["terms"].get(t, {})}
                          for t, (task, cond) in contrasts.items()}}
