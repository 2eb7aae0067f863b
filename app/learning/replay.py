"""Replay evaluation (sec. 5.1): recorded sessions re-learned with every implication model.

The recorded states, actions and direct evidence stay fixed; each method rebuilds the feedback
sets of the derived evidence, and PIE re-runs step by step from the same initial belief. At the
earliest task-completion step across participants (the number of joint steps every participant
has, `metrics.earliest_completion_step`) we report, mean ± SE over participants: F1 of all derived
labels so far against the participant's labels (`f1`, `f1_macro`, `f1_weighted`, `accuracy`,
`metrics.F1_NAMES`), the L2 error of the estimate, and the rollout
conflict proportion; plus the F1 curve over steps (mean over participants, labels as the method
held them at that step, revisions included).

A pure function of its inputs and `seed`: participant p starts from `initial_belief` drawn with
`seed_rng(episode_seed(seed, p, 0), 0)` and step s updates with `seed_rng(that, 2, s)`, for every
method alike; joblib only spreads participants over processes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
from joblib import Parallel, delayed

from app.domains import get_domain
from app.learning import metrics
from app.learning.evidence import Options
from app.learning.learner import Belief, LearnerConfig, UpdateResult, initial_belief, update
from app.learning.policy import PURPOSE_INITIAL_BELIEF, PURPOSE_UPDATE, seed_rng
from app.learning.simulate import Cohort, episode_seed, participant_history

__all__ = [
    "DEFAULT_METHODS",
    "Recorded",
    "replay",
    "replay_participant",
    "replay_recorded",
    "replay_updates",
]

DEFAULT_METHODS = ("human", "implied", "fixed", "no_prior", "implied_knn")
Runner = Callable[[list[Callable[[], Any]]], list[Any]]
LLM_METHODS = ("llm", "llm_h", "llm_b", "llm_hb")


def _llm_context(domain: Any, client: Any, initial_states: Sequence[str]) -> Any:
    """An LLMContext for one participant (goal text of each of their episodes)."""
    # deferred: loads httpx
    from app.learning.llm import LLMContext, goal_text

    goals = [goal_text(domain, domain.initial_state(which)) for which in initial_states]
    return LLMContext(client, domain.NAME, goals, feature_names=tuple(domain.feature_names))


def _step_ends(history: Sequence[Options]) -> list[int]:
    """For each global step s, the history length that includes steps 0..s."""
    steps = metrics.step_index(history)
    return [i + 1 for i in range(len(steps)) if i + 1 == len(steps) or steps[i + 1] != steps[i]]


def replay_updates(
    config: LearnerConfig,
    histories: Iterable[Sequence[Options]],
    belief: Belief,
    seed: int,
    llm: Any = None,
) -> Iterator[UpdateResult | None]:
    """PIE re-run step by step, as the server runs it: one update per history prefix.

    Step s updates with `seed_rng(seed, 2, s)`; an empty prefix (nothing recorded yet) leaves
    the belief as it was and yields None. An LLM context sees the belief *before* the step's
    update (LLM-B, LLM-HB).
    """
    for s, history in enumerate(histories):
        if not history:
            yield None
            continue
        if llm is not None:
            llm.belief = belief.samples
        result = update(config, history, belief, seed_rng(seed, PURPOSE_UPDATE, s), llm=llm)
        belief = result.belief
        yield result


def replay_participant(
    domain_name: str,
    history: Sequence[Options],
    w_true: np.ndarray,
    method: str,
    config: LearnerConfig,
    seed: int,
    eval_step: int,
    llm: Any = None,
    initial_states: Sequence[str] = (),
    conflict: bool = True,
) -> dict[str, Any]:
    """One participant under one method: F1 curve to `eval_step` and the metrics at it.

    `conflict` False skips the rollouts of the conflict proportion (nan), e.g. for a power
    analysis of another metric.
    """
    domain = get_domain(domain_name)
    config = replace(config, implication=method)
    ends = _step_ends(history)[:eval_step]
    belief = initial_belief(len(domain.feature_names), seed_rng(seed, PURPOSE_INITIAL_BELIEF),
                            config.weight_samples)
    ctx = _llm_context(domain, llm, initial_states) if method in LLM_METHODS else None
    reference = metrics.human_labels(history)
    curves: dict[str, list[float]] = {name: [] for name in metrics.F1_NAMES}
    fallbacks = 0
    updates = replay_updates(config, (history[:end] for end in ends), belief, seed, ctx)
    for end, result in zip(ends, updates, strict=True):
        assert result is not None  # every prefix here holds at least one step
        belief = result.belief
        for name, score in metrics.f1_scores(result.labels, reference[:end]).items():
            curves[name].append(score)
        fallbacks += len(result.info.get("fallbacks", ()))
    estimate = belief.estimate
    return {
        **{f"{name}_curve": curve for name, curve in curves.items()},
        **{name: curve[-1] if curve else math.nan for name, curve in curves.items()},
        "l2": metrics.l2_error(estimate, w_true),
        "conflict": (metrics.conflict_proportion(domain, estimate, w_true, config.gamma)
                     if conflict else math.nan),
        "estimate": estimate.tolist(),
        "llm_fallbacks": fallbacks,
    }


def _clean(value: float) -> float | None:
    """nan -> None so the JSON stays strict."""
    return None if value is None or math.isnan(value) else float(value)


SUMMARY_METRICS = (*metrics.F1_NAMES, "l2", "conflict")


def _summary(rows: list[dict[str, Any]], eval_step: int) -> dict[str, Any]:
    """Mean ± SE of each metric over participants, and the mean curve of every F1 variant."""
    out: dict[str, Any] = {}
    for name in SUMMARY_METRICS:
        mean, se = metrics.mean_se([r[name] for r in rows])
        out[name] = {"mean": _clean(mean), "se": _clean(se)}
    for name in metrics.F1_NAMES:
        out[f"{name}_curve"] = [
            _clean(metrics.mean_se([r[f"{name}_curve"][s] for r in rows])[0])
            for s in range(eval_step)
        ]
    out["per_participant"] = {n: [_clean(r[n]) for r in rows] for n in SUMMARY_METRICS}
    if any(r["llm_fallbacks"] for r in rows):
        out["llm_fallbacks"] = sum(r["llm_fallbacks"] for r in rows)
    return out


@dataclass(frozen=True)
class Recorded:
    """One participant's recorded session: the history, their true w, episode initial states."""

    participant: int  # stable id (seeds the initial belief)
    history: Sequence[Options]
    w_true: np.ndarray
    initial_states: tuple[str, ...] = ()  # per episode (the LLM prompts' task goals)


def replay_recorded(
    domain_name: str,
    sessions: Sequence[Recorded],
    methods: Sequence[str] = DEFAULT_METHODS,
    config: LearnerConfig | None = None,
    seed: int = 0,
    n_jobs: int = 1,
    eval_step: int | None = None,
    method_configs: Mapping[str, LearnerConfig] | None = None,
    llm: Any = None,
    runner: Runner | None = None,
    conflict: bool = True,
) -> dict[str, Any]:
    """Every method on every recorded session (e.g. re-imported study data); see `replay`.

    `runner` runs the independent (method, participant) jobs, zero-argument callables, and
    returns their results in order (default: joblib over `n_jobs` processes).
    """
    base = config or LearnerConfig()
    overrides = dict(method_configs or {})
    if not sessions:
        raise ValueError("need at least one recorded session")
    if any(m in LLM_METHODS for m in methods) and llm is None:
        raise ValueError("the LLM methods need llm=LLMClient(...)")
    counts = [metrics.step_count(r.history) for r in sessions]
    step = metrics.earliest_completion_step(counts) if eval_step is None else int(eval_step)
    if not 1 <= step <= min(counts):
        raise ValueError(f"eval_step {step} outside 1..{min(counts)} (the shortest participant)")
    jobs = [
        partial(replay_participant,
                domain_name, r.history, np.asarray(r.w_true, float), m, overrides.get(m, base),
                episode_seed(seed, r.participant, 0), step, llm, r.initial_states, conflict)
        for m in methods
        for r in sessions
    ]
    if runner is None:
        rows = Parallel(n_jobs=n_jobs)(delayed(job)() for job in jobs)
    else:
        rows = runner(jobs)
    n = len(sessions)
    return {
        "domain": domain_name,
        "participants": n,
        "eval_step": step,
        "methods": {m: _summary(rows[i * n:(i + 1) * n], step) for i, m in enumerate(methods)},
    }


def replay(
    cohort: Cohort,
    methods: Sequence[str] = DEFAULT_METHODS,
    config: LearnerConfig | None = None,
    seed: int = 0,
    n_jobs: int = 1,
    eval_step: int | None = None,
    method_configs: Mapping[str, LearnerConfig] | None = None,
    llm: Any = None,
    runner: Runner | None = None,
    conflict: bool = True,
) -> dict[str, Any]:
    """Every method on every participant of `cohort`; JSON-able summary per method.

    `config` is the shared PIE setting (default: the cohort's own); `method_configs` overrides it
    per method (e.g. GP hyperparameters chosen by cross-validation). `llm` is the LLMClient the
    LLM methods use. `eval_step` defaults to the earliest task-completion step.
    """
    domain = get_domain(cohort.domain)
    sessions = [
        Recorded(p.participant, participant_history(domain, p), np.asarray(p.w_true),
                 tuple(e.initial_state for e in p.episodes))
        for p in cohort.participants
    ]
    base = config or LearnerConfig.from_dict(cohort.config)
    return replay_recorded(cohort.domain, sessions, methods, base, seed, n_jobs, eval_step,
                           method_configs, llm, runner, conflict)
