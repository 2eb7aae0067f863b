"""Replay one recorded trace under one implication method: F1 and L2 error at every timestep.

Section 5.1: the recorded states, actions and direct evidence stay fixed; only the feedback sets
are rebuilt by the method, and PIE is re-run step by step exactly as the server does it
(belief from ``seed_rng(seed, 0)``, the update after step t from ``seed_rng(seed, 2, t)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.domains import get_domain
from app.evaluation.traces import Trace
from app.learning import metrics
from app.learning.learner import LearnerConfig, initial_belief
from app.learning.policy import PURPOSE_INITIAL_BELIEF, seed_rng
from app.learning.replay import replay_updates


@dataclass(frozen=True)
class Curve:
    """Per-timestep metrics of one (participant, task, method, variant) replay."""

    participant: str
    task: str
    method: str
    variant: str
    f1: np.ndarray  # (n_steps,) F1 of all derived labels so far; nan before the first label
    l2: np.ndarray  # (n_steps,) ‖ŵ_t − w_true‖
    estimates: np.ndarray  # (n_steps, d)
    conflict: float = float("nan")  # conflict proportion at the evaluation step
    labels: list[dict[str, bool]] = field(default_factory=list)  # derived labels at the end
    config: dict = field(default_factory=dict)
    fallbacks: list[dict] = field(default_factory=list)  # LLM answers left to the fixed rule
    # (n_steps,) each: the other F1 readings of the same labels (metrics.F1_NAMES)
    f1_macro: np.ndarray = field(default_factory=lambda: np.zeros(0))
    f1_weighted: np.ndarray = field(default_factory=lambda: np.zeros(0))
    accuracy: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict:
        """JSON-able record (nan -> None)."""
        return {
            "participant": self.participant,
            "task": self.task,
            "method": self.method,
            "variant": self.variant,
            **{name: _jsonable(getattr(self, name)) for name in metrics.F1_NAMES},
            "l2": _jsonable(self.l2),
            "conflict": None if np.isnan(self.conflict) else float(self.conflict),
            "config": self.config,
            "llm_fallbacks": self.fallbacks,
        }


def _jsonable(values: np.ndarray) -> list[float | None]:
    return [None if np.isnan(v) else float(v) for v in values]


def _llm_context(trace: Trace, config: LearnerConfig, client):  # noqa: ANN001, ANN202
    """An LLMContext for an LLM method (goal text per episode from the trace), else None."""
    if not config.implication.startswith("llm"):
        return None
    if client is None:
        raise ValueError(f"implication {config.implication!r} needs an LLM client (llm=...)")
    # deferred: loads httpx
    from app.learning.llm import LLMContext

    dom = get_domain(trace.task)
    return LLMContext(client, dom.NAME, trace.goals, feature_names=tuple(dom.feature_names))


def replay(
    trace: Trace,
    config: LearnerConfig,
    variant: str = "both",
    max_step: int | None = None,
    eval_step: int | None = None,
    llm=None,
) -> Curve:
    """Re-run PIE on `trace` with `config.implication`, recording F1 and L2 after each step."""
    last = trace.n_steps - 1 if max_step is None else min(max_step, trace.n_steps - 1)
    dim = int(trace.w_true.shape[0])
    belief = initial_belief(dim, seed_rng(trace.seed, PURPOSE_INITIAL_BELIEF),
                            k=config.weight_samples)
    scores = {name: np.full(last + 1, np.nan) for name in metrics.F1_NAMES}
    l2 = np.full(last + 1, np.nan)
    estimates = np.zeros((last + 1, dim))
    labels: list[dict[str, bool]] = []
    ctx = _llm_context(trace, config, llm)
    fallbacks: list[dict] = []
    histories = [trace.upto(t) for t in range(last + 1)]  # prefixes of trace.history
    reference = metrics.human_labels(trace.history)
    updates = replay_updates(config, histories, belief, trace.seed, ctx)
    for t, (history, result) in enumerate(zip(histories, updates, strict=True)):
        if result is not None:  # None: nothing recorded up to t, belief unchanged
            belief, labels = result.belief, result.labels
            fallbacks += result.info.get("fallbacks", [])
            for name, score in metrics.f1_scores(labels, reference[:len(history)]).items():
                scores[name][t] = score
        estimates[t] = belief.estimate
        l2[t] = metrics.l2_error(belief.estimate, trace.w_true)
    conflict = float("nan")
    if eval_step is not None and eval_step <= last:
        conflict = float(
            metrics.conflict_proportion(
                get_domain(trace.task), estimates[eval_step], trace.w_true, config.gamma
            )
        )
    return Curve(
        trace.participant, trace.task, config.implication, variant, scores["f1"], l2, estimates,
        conflict, labels, config.to_dict(), fallbacks, scores["f1_macro"],
        scores["f1_weighted"], scores["accuracy"],
    )
