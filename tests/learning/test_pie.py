"""Eq. 1 by hand, its gradient, and the refinement loop's criteria."""

from __future__ import annotations

import numpy as np
import pytest

from app.learning import pie
from app.learning.implication import fixed_labels
from tests.learning.helpers import make_options, random_history


def test_eq1_hand_computed_two_sets() -> None:
    w = np.array([0.6, 0.8])
    phi = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
    accepted_chosen = make_options([0.0, 0.5, 0.0], phi, chosen=0, direct=True)
    rejected_chosen = make_options([0.0, 0.5, 0.0], phi, chosen=1, direct=False, t=1)
    history = [accepted_chosen, rejected_chosen]
    arrays = pie.pack(history, fixed_labels(history), beta_exp=2.0, beta_imp=9.0, gamma=1.0)
    value, grad = pie.value_and_gradient(arrays, w)
    # u = β (R_goal + γ w·φ) = 2 [0.6, 1.3, 0]
    e = np.exp([1.2, 2.6, 0.0])
    p = e / e.sum()
    # set 1: f⁺ = {a0}; set 2 (negative button): f⁺ = {a0, a2}
    expected = (1.2 - np.log(e.sum())) + (np.log(e[0] + e[2]) - np.log(e.sum()))
    assert value[0] == pytest.approx(expected, abs=1e-12)
    phis = np.array(phi)
    q = np.array([e[0], 0.0, e[2]]) / (e[0] + e[2])
    expected_grad = 2.0 * (phis[0] - p @ phis) + 2.0 * (q @ phis - p @ phis)
    np.testing.assert_allclose(grad[0], expected_grad, atol=1e-12)


def test_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    history = random_history(rng, steps=12)
    arrays = pie.pack(history, fixed_labels(history), 1.5, 0.7, 5.0)
    w = rng.normal(size=(3, 4))
    _, grad = pie.value_and_gradient(arrays, w)
    h = 1e-6
    for j in range(4):
        step = np.zeros(4)
        step[j] = h
        numeric = (pie.log_likelihood(arrays, w + step) - pie.log_likelihood(arrays, w - step)) / (
            2 * h
        )
        np.testing.assert_allclose(grad[:, j], numeric, rtol=1e-6, atol=1e-6)


def test_uninformative_sets_are_skipped() -> None:
    only = make_options([0.0], [[1.0, 0.0]], chosen=0, direct=False)  # f⁺ empty
    none = make_options([0.0, 1.0], [[1.0, 0.0], [0.0, 1.0]], chosen=0, direct=None)
    everything = make_options([0.0, 1.0], [[1.0, 0.0], [0.0, 1.0]], chosen=0, direct=True)
    labels = [{}, {}, {"a1": True}]
    arrays = pie.pack([only, none, everything], labels, 1.0, 1.0, 5.0)
    assert arrays.n_sets == 0
    value, grad = pie.value_and_gradient(arrays, np.array([[1.0, 0.0]]))
    assert value[0] == 0.0 and not grad.any()


def test_missing_derived_label_is_an_error() -> None:
    o = make_options([0.0, 1.0], [[1.0], [0.0]], chosen=0, direct=True)
    with pytest.raises(ValueError, match="no derived label"):
        pie.pack([o], [{}], 1.0, 1.0, 1.0)


def _two_d_history() -> list:
    """Feedback favouring feature 0 over feature 1."""
    phi = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
    return [make_options([0.0, 0.0, 0.0], phi, chosen=0, direct=True, t=t) for t in range(5)]


@pytest.mark.parametrize("criterion", pie.CRITERIA)
def test_refine_moves_towards_the_optimum_and_counts(criterion: str) -> None:
    history = _two_d_history()
    arrays = pie.pack(history, fixed_labels(history), 1.0, 1.0, 1.0)
    start = pie.project(np.array([[0.0, 1.0], [-1.0, 0.2]]))
    w, iterations, value = pie.refine(arrays, start, 0.05, 2000, 1e-6, criterion)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0)
    assert (iterations > 0).all() and (iterations < 2000).all()
    np.testing.assert_allclose(value, pie.log_likelihood(arrays, w))
    # maximiser on the circle: angle θ maximising the likelihood, found by a grid
    angles = np.linspace(-np.pi, np.pi, 20001)
    grid = np.column_stack([np.cos(angles), np.sin(angles)])
    best = grid[np.argmax(pie.log_likelihood(arrays, grid))]
    np.testing.assert_allclose(w, np.tile(best, (2, 1)), atol=2e-3)


def test_refine_step_threshold_stops_early_and_zero_iterations_keeps_start() -> None:
    history = _two_d_history()
    arrays = pie.pack(history, fixed_labels(history), 1.0, 1.0, 1.0)
    start = np.array([[0.0, 1.0]])
    w, iterations, _ = pie.refine(arrays, start, 1e-4, 1000, 1e-3, "step")
    assert iterations.tolist() == [1]  # ‖Δw‖ ≈ 1e-4 ‖∇‖ < 1e-3 after one step
    assert 0 < np.linalg.norm(w - start) < 1e-3
    same, none, _ = pie.refine(arrays, start, 1e-4, 0, 1e-3, "step")
    np.testing.assert_array_equal(same, start)
    assert none.tolist() == [0]


def test_unknown_criterion() -> None:
    with pytest.raises(ValueError, match="valid: step, loglik, grad"):
        pie.refine(pie.pack([], [], 1.0, 1.0, 1.0, dim=2), np.ones((1, 2)), 0.1, 1, 0.1, "x")


def test_accepted_set_far_below_the_maximum_does_not_underflow() -> None:
    o = make_options([0.0, 800.0, 799.0], [[0.0], [0.0], [0.0]], chosen=0, direct=True)
    other = make_options([0.0, 1.0], [[1.0], [0.0]], chosen=0, direct=True, t=1)
    history = [o, other]
    arrays = pie.pack(history, fixed_labels(history), 1.0, 1.0, 1.0)
    value, grad = pie.value_and_gradient(arrays, np.array([[1.0]]))
    # set 1: 0 − lse(0, 800, 799); set 2: u = [1, 1], log ½
    expected = -800.0 - np.log1p(np.exp(-1.0)) - np.log(2.0)
    assert value[0] == pytest.approx(expected, abs=1e-9)
    assert np.isfinite(grad).all()


def _random_arrays(rng: np.random.Generator, n: int, width: int, d: int) -> pie.FeedbackArrays:
    """Feedback sets of varying size with padding, both modalities, large and small rewards."""
    history, labels = [], []
    for t in range(n):
        size = int(rng.integers(2, width + 1))
        o = make_options(list(rng.normal(0, 3, size)), rng.normal(0, 1, (size, d)).tolist(),
                         chosen=int(rng.integers(size)), direct=bool(rng.random() < 0.6), t=t)
        history.append(o)
        labels.append({k: bool(rng.random() < 0.5) for k in o.keys})
    return pie.pack(history, labels, 2.0, 0.5, 1.5)


@pytest.mark.parametrize("criterion", pie.CRITERIA)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_ascent_is_the_numpy_reference(criterion: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    arrays = _random_arrays(rng, n=[1, 12, 60][seed], width=9, d=5)
    start = rng.normal(size=(10, 5))
    start[3] = 0.0  # a zero sample stays zero
    fast = pie.refine(arrays, start, 1e-3, 400, 1e-4, criterion)
    slow = pie.refine_reference(arrays, start, 1e-3, 400, 1e-4, criterion)
    np.testing.assert_array_equal(fast[1], slow[1])  # the same number of steps, sample by sample
    assert fast[1].max() > 1  # the comparison saw real ascents
    np.testing.assert_allclose(fast[0], slow[0], atol=1e-12)
    np.testing.assert_allclose(fast[2], slow[2], rtol=1e-10, atol=1e-9)


def test_the_compiled_ascent_with_no_feedback_set_keeps_the_projected_start() -> None:
    arrays = pie.pack([], [], 1.0, 1.0, 1.0, dim=3)
    start = np.array([[3.0, 0.0, 4.0]])
    w, iterations, value = pie.refine(arrays, start, 0.1, 10, 1e-3)
    np.testing.assert_allclose(w, [[0.6, 0.0, 0.8]])
    assert iterations.tolist() == [0] and value.tolist() == [0.0]
