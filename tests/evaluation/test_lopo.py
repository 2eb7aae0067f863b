"""LOPO hyperparameter choice: grids as in the appendix, splits, and no leakage of the held-out."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.evaluation import lopo
from app.evaluation.traces import Trace
from app.learning.evidence import Options
from app.learning.learner import LearnerConfig
from tests.evaluation.cohort import cohort


def test_grids_are_the_appendix_grids():
    assert len(lopo.GP_GRID) == 25
    assert {g["signal_variance"] for g in lopo.GP_GRID} == {0.25, 0.5, 1.0, 2.0, 4.0}
    assert {g["bias_variance"] for g in lopo.GP_GRID} == {0.05, 0.1, 0.2, 0.5, 1.0}
    assert [g["knn_k"] for g in lopo.KNN_GRID] == [3, 5, 7, 9]


def test_split_is_80_20_of_the_others_and_never_holds_the_held_out():
    people = [f"p{i}" for i in range(11)]
    for held in people:
        train, val = lopo.split_others(people, held, seed=3)
        assert held not in train + val
        assert sorted(train + val) == sorted(p for p in people if p != held)
        assert len(val) == 2 and len(train) == 8
    assert lopo.split_others(people, "p0", 3) == lopo.split_others(people, "p0", 3)


def _poison(trace: Trace) -> Trace:
    """Every label and every direct evidence of the held-out participant inverted."""
    def flip(o: Options) -> Options:
        labels = {k: not v for k, v in (o.human_labels or {}).items()}
        direct = None if o.direct is None else not o.direct
        return replace(o, human_labels=labels, direct=direct)

    return replace(trace, history=tuple(flip(o) for o in trace.history))


@pytest.mark.parametrize("method", ["implied", "implied_knn"])
def test_poisoned_held_out_does_not_change_its_hyperparameters(method):
    traces = cohort(6)
    base = LearnerConfig(implication=method)
    clean = lopo.select(method, "p2", traces, base)
    poisoned = [(_poison(t) if t.participant == "p2" else t) for t in traces]
    dirty = lopo.select(method, "p2", poisoned, base)
    assert dirty.chosen == clean.chosen
    assert np.allclose(dirty.scores, clean.scores, equal_nan=True)
    # The check can fail: poisoning a validation participant does move the scores.
    victim = clean.validation[0]
    moved = [(_poison(t) if t.participant == victim else t) for t in traces]
    assert not np.allclose(lopo.select(method, "p2", moved, base).scores, clean.scores)


def test_selection_prefers_the_best_validation_score():
    traces = cohort(5)
    sel = lopo.select("implied", "p0", traces, LearnerConfig(implication="implied"))
    best = np.nanmax(np.asarray(sel.scores, float))
    assert sel.scores[lopo.GP_GRID.index(sel.chosen)] == best


@pytest.mark.parametrize("option", [{}, {"gp_variance": "latent"},
                                    {"gp_scope": "collaborator"}])
@pytest.mark.parametrize("variant", ["both", "explicit", "implicit"])
@pytest.mark.parametrize("method", ["implied", "no_prior", "implied_knn"])
def test_batched_grid_scores_equal_the_learners_implication_functions(method, variant, option):
    traces = cohort(5)
    train, val = traces[:3], traces[3:]
    use = {"both": (True, True), "explicit": (True, False), "implicit": (False, True)}[variant]
    base = LearnerConfig(implication=method, use_explicit=use[0], use_implicit=use[1], **option)
    grid = lopo.TUNED[method][::3]
    fast = lopo.grid_scores(base, grid, train, val, seed=0)
    slow = [lopo.validation_f1(replace(base, **g), train, val, seed=0) for g in grid]
    assert np.allclose(fast, slow, equal_nan=True)
    latent = option == {"gp_variance": "latent"}  # the default λ rarely leaves the fixed rule
    assert len(set(np.round(fast, 9))) > 1 or method == "implied_knn" or not latent or (
        variant == "implicit")
    if variant == "implicit" and not option:  # all direct evidence trains it, not D_human alone
        fixed = lopo.validation_f1(replace(base, implication="fixed"), train, val, seed=0)
        assert not np.allclose(fast, fixed)
