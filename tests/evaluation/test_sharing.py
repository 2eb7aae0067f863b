"""Replays sharing GP fits and PIE updates give exactly the curves of separate replays."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app.evaluation.curves import replay
from app.evaluation.run import evaluate
from app.learning import sharing
from app.learning.learner import LearnerConfig
from tests.evaluation.cohort import cohort

FAST = LearnerConfig(max_iteration=50)


def test_shared_replays_equal_separate_ones_and_do_share_work():
    trace = cohort(3, episodes=("1",), max_steps=5)[0]
    configs = [replace(FAST, implication=m) for m in ("implied", "no_prior", "fixed")]
    configs += [replace(FAST, implication="implied", tau=0.75),
                replace(FAST, implication="implied", use_implicit=False)]
    alone = [replay(trace, c) for c in configs]
    with sharing.shared() as counts:
        together = [replay(trace, c) for c in configs]
    for a, b in zip(alone, together, strict=True):
        assert np.array_equal(a.f1, b.f1, equal_nan=True)
        assert np.array_equal(a.estimates, b.estimates)
        assert a.labels == b.labels
    assert counts.get("gp_hits", 0) > 0 and counts.get("pie_hits", 0) > 0


def test_evaluate_tables_are_the_same_as_replaying_each_curve_alone():
    traces = cohort(3, episodes=("1",), max_steps=3)
    result = evaluate(traces, methods=("fixed", "implied", "no_prior"), base=FAST,
                      variants=("both",), taus=(0.25, 0.5), progress=False)
    for curve in result.curves:
        trace = next(t for t in traces if t.participant == curve.participant)
        cfg = LearnerConfig.from_dict(curve.config)
        again = replay(trace, cfg, curve.variant, eval_step=result.eval_steps[curve.task])
        assert np.array_equal(again.f1, curve.f1, equal_nan=True), curve.method
        assert np.array_equal(again.l2, curve.l2), curve.method
