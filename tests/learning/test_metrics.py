"""Inconsistency (sec. 3), F1, L2 and conflict proportion (sec. 5.1) on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.learning.metrics import (
    conflict_proportion,
    earliest_completion_step,
    f1_curve,
    f1_score,
    f1_scores,
    l2_error,
    label_inconsistency,
    mean_se,
    step_count,
    step_index,
    timestep_inconsistency,
)
from tests.learning.helpers import make_options
from tests.learning.toy import DOMAIN as TOY

PHI3 = np.eye(3)


def _history() -> list:
    """Two steps; the participant disagrees with the fixed rule on one label of step 1."""
    return [
        make_options(np.zeros(3), PHI3, 0, True, "robot", 0, {"a1": False, "a2": False}),
        make_options(np.zeros(3), PHI3, 0, True, "human", 0, {"a1": False, "a2": False}),
        make_options(np.zeros(3), PHI3, 1, False, "robot", 1, {"a0": True, "a2": False}),
        make_options(np.zeros(3), PHI3, 2, True, "human", 1, {"a0": False, "a1": False}),
    ]


def test_inconsistency_against_the_fixed_rule() -> None:
    history = _history()
    assert step_index(history) == [0, 0, 1, 1] and step_count(history) == 2
    assert timestep_inconsistency(history) == pytest.approx(1 / 2)
    assert label_inconsistency(history) == pytest.approx(1 / 8)
    everything_agrees = [
        {"a1": False, "a2": False}, {"a1": False, "a2": False},
        {"a0": True, "a2": False}, {"a0": False, "a1": False},
    ]
    assert timestep_inconsistency(history, everything_agrees) == 0.0


def test_episodes_chain_into_global_steps() -> None:
    history = _history() + _history()[:2]  # a new episode restarts at t = 0
    assert step_index(history) == [0, 0, 1, 1, 2, 2]


def test_f1_accepted_is_positive() -> None:
    human = [{"a": True, "b": True, "c": False, "d": False}]
    derived = [{"a": True, "b": False, "c": True, "d": False}]
    assert f1_score(derived, human) == pytest.approx(2 * 1 / (2 * 1 + 1 + 1))
    assert f1_score([{"a": False}], [{"a": False}]) == 1.0
    assert math.isnan(f1_score([{}], [{}]))


def test_f1_curve_per_step_and_cumulative() -> None:
    history = _history()
    derived = [{"a1": True, "a2": False}, {"a1": False, "a2": False},
               {"a0": True, "a2": True}, {"a0": False, "a1": False}]
    # step 0: one false positive -> 0; step 1: human positive a0, derived a0 and a2 -> 2/3
    assert f1_curve(history, derived, cumulative=False) == pytest.approx([0.0, 2 / 3])
    # up to step 1: tp 1, fp 2 -> 2 / (2 + 2)
    assert f1_curve(history, derived, cumulative=True) == pytest.approx([0.0, 0.5])


def test_l2_error_normalises_the_estimate() -> None:
    w = np.array([0.6, 0.8])
    assert l2_error(3 * w, w) == pytest.approx(0.0)
    assert l2_error(-w, w) == pytest.approx(2.0)


def test_conflict_proportion_on_the_toy_domain() -> None:
    w = TOY.preference_options["A"]  # a first, c last
    assert conflict_proportion(TOY, w, w, gamma=5.0) == 0.0
    opposite = conflict_proportion(TOY, -w, w, gamma=5.0)
    assert 0.5 <= opposite <= 1.0


def test_earliest_completion_and_mean_se() -> None:
    assert earliest_completion_step([31, 27, 40]) == 27
    with pytest.raises(ValueError):
        earliest_completion_step([])
    mean, se = mean_se([1.0, 2.0, 3.0, math.nan])
    assert mean == 2.0 and se == pytest.approx(1.0 / math.sqrt(3))


@pytest.mark.parametrize("seed", range(6))
def test_f1_variants_equal_scikit_learn_on_random_labels(seed: int) -> None:
    from sklearn.metrics import accuracy_score
    from sklearn.metrics import f1_score as sk_f1

    rng = np.random.default_rng(seed)
    sizes = rng.integers(0, 5, size=12)
    derived, human = [], []
    for i, n in enumerate(sizes):  # ragged sets; a key the human did not label is not scored
        keys = [f"s{i}a{j}" for j in range(n)]
        derived.append({k: bool(rng.random() < 0.4) for k in keys})
        human.append({k: bool(rng.random() < [0.2, 0.5, 0.9][seed % 3]) for k in keys[1:]})
    pairs = [(d[k], h[k]) for d, h in zip(derived, human, strict=True) for k in h]
    y_pred, y_true = [p for p, _ in pairs], [t for _, t in pairs]
    scores = f1_scores(derived, human)
    assert scores["f1"] == pytest.approx(sk_f1(y_true, y_pred))
    assert scores["f1_macro"] == pytest.approx(sk_f1(y_true, y_pred, average="macro"))
    assert scores["f1_weighted"] == pytest.approx(sk_f1(y_true, y_pred, average="weighted"))
    assert scores["accuracy"] == pytest.approx(accuracy_score(y_true, y_pred))


def test_f1_variants_credit_rejected_labels_where_binary_f1_cannot() -> None:
    # all-rejected derived labels vs a human who accepted one of four: binary F1 0 (sec. 5.1's
    # implicit-only puzzle), the other readings credit the three agreeing rejections
    derived = [{"a": False, "b": False, "c": False, "d": False}]
    human = [{"a": True, "b": False, "c": False, "d": False}]
    scores = f1_scores(derived, human)
    assert scores["f1"] == 0.0 and scores["accuracy"] == 0.75
    assert scores["f1_macro"] == pytest.approx((0.0 + 6 / 7) / 2)
    assert scores["f1_weighted"] == pytest.approx(0.75 * 6 / 7)
    assert f1_scores([{"a": False}], [{"a": False}]) == {
        "f1": 1.0, "f1_macro": 1.0, "f1_weighted": 1.0, "accuracy": 1.0}
    assert all(math.isnan(v) for v in f1_scores([{}], [{}]).values())
