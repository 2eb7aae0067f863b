"""Study metrics: implication inconsistency (sec. 3), F1, L2 error, conflict proportion (sec. 5.1).

A "step" of a history is a run of consecutive `Options` with the same `t` (the robot's and the
human's sets of one joint step), so a participant's episodes chain into one global step index.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from app.learning.evidence import Options, action_arrays
from app.learning.implication import fixed_labels
from app.learning.policy import combined_reward

__all__ = [
    "step_index",
    "step_count",
    "human_labels",
    "F1_NAMES",
    "f1_score",
    "f1_scores",
    "f1_curve",
    "l2_error",
    "timestep_inconsistency",
    "label_inconsistency",
    "conflict_proportion",
    "earliest_completion_step",
    "mean_se",
]

Labels = Sequence[dict[str, bool]]


def step_index(history: Sequence[Options]) -> list[int]:
    """Global step of every `Options`: a new step starts whenever `t` changes."""
    steps, current, last = [], -1, None
    for o in history:
        if o.t != last:
            current, last = current + 1, o.t
        steps.append(current)
    return steps


def step_count(history: Sequence[Options]) -> int:
    """Number of joint steps in `history`."""
    return len(set(step_index(history)))


def human_labels(history: Sequence[Options]) -> list[dict[str, bool]]:
    """The participant's labels of each set's unchosen actions ({} where none were given)."""
    return [
        {k: bool(v) for k, v in (o.human_labels or {}).items() if k in o.unchosen}
        for o in history
    ]


def _confusion(derived: Labels, reference: Labels) -> tuple[int, int, int, int]:
    """(tp, fp, fn, tn) over every key labelled on both sides, accepted = positive.

    One pass, no intermediate pairs: the replays score every prefix of every history.
    """
    if len(derived) != len(reference):
        raise ValueError(f"{len(derived)} derived label dicts but {len(reference)} references")
    tp = fp = fn = tn = 0
    for d, r in zip(derived, reference, strict=True):
        if not d or not r:
            continue
        for key, value in d.items():
            human = r.get(key)
            if human is None:
                continue
            if value:
                if human:
                    tp += 1
                else:
                    fp += 1
            elif human:
                fn += 1
            else:
                tn += 1
    return tp, fp, fn, tn


def f1_score(derived: Labels, human: Labels) -> float:
    """F1 of derived labels against human labels, accepted = positive class.

    With no positive label on either side the two agree perfectly: 1.0; with no labels at all: nan.
    """
    tp, fp, fn, tn = _confusion(derived, human)
    if tp + fp + fn + tn == 0:
        return math.nan
    return binary_f1(tp, fp, fn)


def binary_f1(tp: int, fp: int, fn: int) -> float:
    """Accepted-positive F1; 1.0 when neither side has a positive label."""
    return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)


# The label-agreement scores every results file carries (spec-notes "Metrics"): `f1` is the
# accepted-positive binary F1 (this code's historic metric), `f1_macro` the unweighted mean of
# both classes' F1, `f1_weighted` their mean weighted by the participant's label counts (the one
# compared with the paper, docs/learning_sim.md), `accuracy` the share of agreeing labels.
F1_NAMES = ("f1", "f1_macro", "f1_weighted", "accuracy")


def _class_f1(tp: int, fp: int, fn: int) -> float:
    """F1 of one class from its counts (the class is present on some side, so no 0/0)."""
    return 2 * tp / (2 * tp + fp + fn)


def f1_scores(derived: Labels, human: Labels) -> dict[str, float]:
    """`f1`, `f1_macro`, `f1_weighted`, `accuracy` of derived labels against human labels.

    Macro and weighted average the F1 of the classes present on either side, weighted F1 by
    their support among the human labels (scikit-learn's `f1_score(average=...)`); all nan
    without labels.
    """
    tp, fp, fn, tn = _confusion(derived, human)
    labelled = tp + fp + fn + tn
    if not labelled:
        return dict.fromkeys(F1_NAMES, math.nan)
    classes = []  # (F1, support among the human labels) of accepted, then rejected
    if tp + fp + fn:
        classes.append((_class_f1(tp, fp, fn), tp + fn))
    if tn + fn + fp:
        classes.append((_class_f1(tn, fn, fp), tn + fp))
    return {
        "f1": binary_f1(tp, fp, fn),
        "f1_macro": float(np.mean([f for f, _ in classes])),
        "f1_weighted": sum(f * n for f, n in classes) / labelled,
        "accuracy": (tp + tn) / labelled,
    }


def f1_curve(history: Sequence[Options], derived: Labels, cumulative: bool = True) -> list[float]:
    """F1 per global step against the history's human labels: labels of that step or up to it."""
    steps = step_index(history)
    reference = human_labels(history)
    curve = []
    for s in range(max(steps, default=-1) + 1):
        keep = [i for i, si in enumerate(steps) if (si <= s if cumulative else si == s)]
        curve.append(f1_score([derived[i] for i in keep], [reference[i] for i in keep]))
    return curve


def l2_error(estimate: np.ndarray, w_true: np.ndarray) -> float:
    """‖normalise(ŵ) − w‖ (spec-notes); ŵ = 0 counts as ‖w‖."""
    est = np.asarray(estimate, float)
    norm = np.linalg.norm(est)
    est = est / norm if norm > 0 else est
    return float(np.linalg.norm(est - np.asarray(w_true, float)))


def _mismatches(history: Sequence[Options], labels: Labels | None) -> list[tuple[int, bool]]:
    """(global step, mismatch?) for every unchosen-action label the participant gave."""
    labels = fixed_labels(history) if labels is None else labels
    steps = step_index(history)
    reference = human_labels(history)
    return [
        (steps[i], labels[i][k] != reference[i][k])
        for i in range(len(history))
        for k in reference[i]
        if k in labels[i]
    ]


def timestep_inconsistency(history: Sequence[Options], labels: Labels | None = None) -> float:
    """Share of steps with ≥ 1 label mismatch (sec. 3); `labels` default to the fixed rule.

    Only steps with at least one participant label of an unchosen action count; nan if none.
    """
    by_step: dict[int, bool] = {}
    for step, bad in _mismatches(history, labels):
        by_step[step] = by_step.get(step, False) or bad
    return float(np.mean(list(by_step.values()))) if by_step else math.nan


def label_inconsistency(history: Sequence[Options], labels: Labels | None = None) -> float:
    """Share of individual unchosen-action labels that differ (sec. 3); nan if there are none."""
    bad = [b for _, b in _mismatches(history, labels)]
    return float(np.mean(bad)) if bad else math.nan


def _is_argmax(rewards: np.ndarray, index: int, tol: float = 1e-9) -> bool:
    """Whether action `index` attains the maximum of `rewards` (up to float noise)."""
    return bool(rewards[index] >= rewards.max() - tol)


def conflict_proportion(
    domain: Any, estimate: np.ndarray, w_true: np.ndarray, gamma: float, max_steps: int = 200
) -> float:
    """Share of rollout robot actions that are not an argmax of R_R under w (spec-notes).

    From every initial state, the robot acts greedily on ŵ and the human greedily on w, until the
    task completes or `max_steps`; robot actions are pooled over all initial states.
    """
    conflicts = total = 0
    for which in domain.initial_state_ids:
        state = domain.initial_state(which)
        for _ in range(max_steps):
            if domain.is_complete(state):
                break
            _, r_goal, phi = _rollout_arrays(domain, state, "robot")
            choice = int(np.argmax(combined_reward(r_goal, phi, estimate, gamma)))
            conflicts += not _is_argmax(combined_reward(r_goal, phi, w_true, gamma), choice)
            total += 1
            _, h_goal, h_phi = _rollout_arrays(domain, state, "human")
            h_choice = int(np.argmax(combined_reward(h_goal, h_phi, w_true, gamma)))
            state = _rollout_step(domain, state, choice, h_choice)
    return conflicts / total if total else math.nan


@functools.lru_cache(maxsize=1 << 16)
def _rollout_arrays(domain: Any, state: Any, agent: str) -> tuple[tuple, np.ndarray, np.ndarray]:
    """`action_arrays`, memoised: the rollouts of every estimate start from the same initial
    states and revisit the same states (an evaluation runs hundreds; domains and states are
    immutable). Read-only arrays, so no caller can change a cached one."""
    actions, r_goal, phi = action_arrays(domain, state, agent)
    r_goal.flags.writeable = phi.flags.writeable = False
    return tuple(actions), r_goal, phi


@functools.lru_cache(maxsize=1 << 16)
def _rollout_step(domain: Any, state: Any, robot: int, human: int) -> Any:
    """The state after the robot's and the human's actions by index, memoised as above."""
    return domain.step(state, _rollout_arrays(domain, state, "robot")[0][robot],
                       _rollout_arrays(domain, state, "human")[0][human])


def earliest_completion_step(step_counts: Sequence[int]) -> int:
    """Steps every participant has data for: the minimum of their step counts (sec. 5.1).

    Evaluate at global step index ``result - 1`` (labels and belief after that many steps).
    """
    if not step_counts:
        raise ValueError("need at least one participant's step count")
    return int(min(step_counts))


def mean_se(values: Sequence[float]) -> tuple[float, float]:
    """Mean and standard error (SD / √n) across participants, ignoring nan; SE 0 for n = 1."""
    arr = np.asarray([v for v in values if not math.isnan(v)], float)
    if arr.size == 0:
        return math.nan, math.nan
    se = float(arr.std(ddof=1) / np.sqrt(arr.size)) if arr.size > 1 else 0.0
    return float(arr.mean()), se
