"""Fixed rule, Eq. 4 mixture, IMPLIED relabelling, KNN, human oracle, registry."""

from __future__ import annotations

import numpy as np
import pytest

from app.learning.gp import LinearGPClassifier
from app.learning.implication import (
    direct_evidence,
    fixed_labels,
    get_implication,
    implication_names,
    mixture,
    nearest,
    observation_features,
    register,
)
from app.learning.learner import LearnerConfig
from tests.learning.helpers import make_options

PHI = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]


@pytest.mark.parametrize(
    ("collaborator", "direct", "derived"),
    [("robot", True, False), ("robot", False, True), ("human", True, False)],
)
def test_fixed_rule_both_modalities_and_signs(collaborator: str, direct: bool, derived: bool):
    o = make_options([0.0, 0.1, 0.2], PHI, chosen=1, direct=direct, collaborator=collaborator)
    labels, info = get_implication("fixed")([o], LearnerConfig(), np.random.default_rng(0))
    assert labels == [{"a0": derived, "a2": derived}]
    assert info["model"] == "fixed"


def test_fixed_rule_skips_sets_without_feedback() -> None:
    o = make_options([0.0, 0.1], PHI[:2], chosen=0, direct=None)
    assert fixed_labels([o]) == [{}]


def test_eq4_mixture_with_given_mu_and_v() -> None:
    p_fixed, mu = np.array([1.0, 0.0, 1.0]), np.array([0.2, 0.9, 0.5])
    v = np.array([0.05, 0.2, 0.25])
    lam = 1 - 4 * v  # λ = [0.8, 0.2, 0]
    np.testing.assert_allclose(mixture(p_fixed, mu, v), (1 - lam) * p_fixed + lam * mu)
    np.testing.assert_allclose(mixture(p_fixed, mu, v), [0.36, 0.18, 1.0])
    # appendix: with Bernoulli variance v = μ(1 − μ), λ = 4(μ − 0.5)²
    m = np.linspace(0, 1, 11)
    np.testing.assert_allclose(mixture(np.zeros(11), m, m * (1 - m)), 4 * (m - 0.5) ** 2 * m)


def _evidence_history(n_steps: int, rng: np.random.Generator) -> list:
    """Robot sets where an action is acceptable iff its feature 0 is positive."""
    history = []
    for t in range(n_steps):
        phi = rng.normal(size=(4, 2))
        chosen = int(rng.integers(4))
        history.append(make_options(np.zeros(4), phi, chosen, bool(phi[chosen, 0] > 0), t=t))
    return history


def test_implied_equals_fixed_until_both_labels_seen() -> None:
    config = LearnerConfig(implication="implied")
    positive = make_options([0.0, 0.0, 0.0], PHI, chosen=0, direct=True)
    labels, info = get_implication("implied")([positive], config, np.random.default_rng(0))
    assert labels == fixed_labels([positive]) and info["fitted"] is False


def test_implied_learns_against_the_fixed_rule_and_relabels_the_past() -> None:
    rng = np.random.default_rng(11)
    history = _evidence_history(40, rng)
    # step 0 in isolation: fixed; with 40 steps of evidence, the GP revises its derived labels
    config = LearnerConfig(implication="implied")
    first, _ = get_implication("implied")(history[:1], config, rng)
    later, info = get_implication("implied")(history, config, rng)
    assert info["fitted"] and info["n_direct"] == 40
    assert first[0] == fixed_labels(history[:1])[0]
    truth = [{o.keys[i]: bool(o.phi[i, 0] > 0) for i in range(4) if i != o.chosen} for o in history]
    fixed = fixed_labels(history)

    def accuracy(labels) -> float:  # noqa: ANN001
        pairs = [(lab[k], tr[k]) for lab, tr in zip(labels, truth, strict=True) for k in tr]
        return np.mean([a == b for a, b in pairs])

    assert accuracy(later) > accuracy(fixed) + 0.15
    # the past is relabelled: early steps differ from what was derived when they happened
    assert any(later[t] != fixed[t] for t in range(10))


def test_implied_matches_eq4_on_the_gp_moments() -> None:
    rng = np.random.default_rng(2)
    history = _evidence_history(15, rng)
    config = LearnerConfig(implication="implied", tau=0.5, gp_variance="latent")
    labels, _ = get_implication("implied")(history, config, rng)
    no_prior, _ = get_implication("no_prior")(history, config, rng)
    Z, y = direct_evidence(history)
    gp = LinearGPClassifier(config.signal_variance, config.bias_variance).fit(Z, y)
    for o, lab, np_lab in zip(history, labels, no_prior, strict=True):
        others = [i for i in range(4) if i != o.chosen]
        mu, v = gp.probability_moments(observation_features(o)[others])
        p = mixture(np.full(3, 0.0 if o.direct else 1.0), mu, v)
        assert lab == {o.keys[i]: bool(pi > 0.5) for i, pi in zip(others, p, strict=True)}
        assert np_lab == {o.keys[i]: bool(m > 0.5) for i, m in zip(others, mu, strict=True)}


def test_knn_votes_of_nearest_direct_evidence() -> None:
    # direct evidence at feature x: rejected around x = -2, accepted around x = +2
    points = [(-2.0, False), (-1.9, False), (-2.1, False), (2.0, True), (2.1, True), (1.9, True)]
    sets = [
        make_options([0.0, 0.0], [[x], [x + 0.05]], chosen=0, direct=ok, t=t)
        for t, (x, ok) in enumerate(points)
    ]
    config = LearnerConfig(implication="implied_knn", knn_k=3)
    labels, info = get_implication("implied_knn")(sets, config, np.random.default_rng(0))
    assert info["fitted"]
    # the unchosen action beside a rejected one has 3 rejected neighbours: μ = 0, λ = 1 -> P = 0,
    # against the fixed rule's "accepted"; beside an accepted one, μ = 1 -> accepted
    assert [lab["a1"] for lab in labels] == [False, False, False, True, True, True]
    assert [lab["a1"] for lab in fixed_labels(sets)] == [True, True, True, False, False, False]
    # with k = 6 every vote is 1/2: λ = 0 and the fixed prior decides
    wide, _ = get_implication("implied_knn")(
        sets, LearnerConfig(implication="implied_knn", knn_k=6), np.random.default_rng(0)
    )
    assert wide == fixed_labels(sets)


def test_human_oracle_and_missing_labels_fall_back() -> None:
    o = make_options([0.0, 0.0, 0.0], PHI, chosen=0, direct=True, human_labels={"a1": True})
    labels, info = get_implication("human")([o], LearnerConfig(), np.random.default_rng(0))
    assert labels == [{"a1": True, "a2": False}]
    assert info["missing_human_labels"] == 1


def test_unknown_name_lists_valid_ones_and_register_adds() -> None:
    with pytest.raises(ValueError, match="unknown implication 'nope'; valid: .*implied.*llm_hb"):
        get_implication("nope")

    def everything_accepted(history, config, rng, llm=None):  # noqa: ANN001, ARG001
        return [{k: True for k in o.unchosen} for o in history], {"model": "all"}

    register("test_all_accepted", everything_accepted)
    assert get_implication("test_all_accepted") is everything_accepted
    assert "test_all_accepted" in implication_names()


def test_bernoulli_variance_uses_lambda_four_mu_minus_half_squared() -> None:
    rng = np.random.default_rng(2)
    history = _evidence_history(15, rng)
    config = LearnerConfig(implication="implied", gp_variance="bernoulli")
    labels, _ = get_implication("implied")(history, config, rng)
    latent, _ = get_implication("implied")(
        history, LearnerConfig(implication="implied", gp_variance="latent"), rng)
    assert LearnerConfig().gp_variance == "bernoulli"  # the appendix's derivation is the default
    Z, y = direct_evidence(history)
    gp = LinearGPClassifier(config.signal_variance, config.bias_variance).fit(Z, y)
    for o, lab in zip(history, labels, strict=True):
        others = [i for i in range(4) if i != o.chosen]
        mu = gp.probability_moments(observation_features(o)[others])[0]
        p_fixed = 0.0 if o.direct else 1.0
        lam = 4.0 * (mu - 0.5) ** 2  # appendix: λ = 1 − 4μ(1 − μ)
        p = (1.0 - lam) * p_fixed + lam * mu
        assert lab == {o.keys[i]: bool(pi > 0.5) for i, pi in zip(others, p, strict=True)}
    # Var[σ(f)] ≤ μ(1 − μ): the Bernoulli λ is never larger, so it never departs more often
    fixed = fixed_labels(history)

    def departures(lab) -> int:  # noqa: ANN001
        return sum(a[k] != f[k] for a, f in zip(lab, fixed, strict=True) for k in f)

    assert departures(labels) <= departures(latent)
    with pytest.raises(ValueError, match="gp_variance"):
        LearnerConfig(gp_variance="nope")


def test_collaborator_scope_fits_the_robot_gp_on_robot_evidence_only() -> None:
    rng = np.random.default_rng(5)
    robot = _evidence_history(20, rng)
    humans = [make_options(np.zeros(4), rng.normal(size=(4, 2)), 0, True, "human", t=t)
              for t in range(20)]
    history = [o for pair in zip(robot, humans, strict=True) for o in pair]
    config = LearnerConfig(implication="implied", gp_scope="collaborator")
    labels, info = get_implication("implied")(history, config, rng)
    alone, _ = get_implication("implied")(robot, LearnerConfig(implication="implied"), rng)
    # robot sets: exactly the pooled model on robot evidence alone; human sets (all accepted
    # implicit evidence, P_learned undefined): the fixed rule
    assert labels[0::2] == alone and labels[1::2] == fixed_labels(humans)
    assert info["fitted_robot"] is True and info["fitted_human"] is False
    assert info["n_direct"] == 40
    with pytest.raises(ValueError, match="gp_scope"):
        LearnerConfig(gp_scope="nope")


@pytest.mark.parametrize("seed", range(6))
def test_nearest_equals_the_full_stable_sort_with_ties_and_repeated_rows(seed):
    rng = np.random.default_rng(seed)
    levels = rng.integers(2, 4)  # few distinct values: many equal distances and repeated rows
    train = rng.integers(0, levels, size=(rng.integers(1, 120), 4)).astype(float) / 3
    query = rng.integers(0, levels, size=(rng.integers(0, 60), 4)).astype(float) / 3
    k = int(rng.integers(1, 12))
    full = np.argsort(((query[:, None, :] - train[None, :, :]) ** 2).sum(axis=2), axis=1,
                      kind="stable")[:, :k]
    assert np.array_equal(nearest(train, query, k), full)
