"""β_imp and β_exp recovered by maximum likelihood from synthetic practice feedback."""

from __future__ import annotations

import numpy as np
from scipy.special import softmax

from app.learning.beta import fit_betas, modality_log_likelihood
from app.learning.implication import fixed_labels
from tests.learning.helpers import make_options

W = np.array([0.6, -0.8, 0.0])
GAMMA = 2.0


def _synthetic(rng: np.random.Generator, beta_imp: float, beta_exp: float, steps: int) -> list:
    """Human choices Boltzmann on R_H; accept button with probability P(f⁺ = {a_R}) of Eq. 1."""
    history = []
    for t in range(steps):
        r_goal, phi = rng.normal(size=5), rng.normal(size=(5, 3))
        reward = r_goal + GAMMA * phi @ W
        human = int(rng.choice(5, p=softmax(beta_imp * reward)))
        history.append(make_options(r_goal, phi, human, True, "human", t))
        r_goal, phi = rng.normal(size=5), rng.normal(size=(5, 3))
        robot = int(rng.integers(5))
        accept = rng.random() < softmax(beta_exp * (r_goal + GAMMA * phi @ W))[robot]
        history.append(make_options(r_goal, phi, robot, bool(accept), "robot", t))
    return history


def test_fit_recovers_known_betas() -> None:
    history = _synthetic(np.random.default_rng(4), beta_imp=2.0, beta_exp=0.5, steps=1500)
    fit = fit_betas(history, W, gamma=GAMMA)
    assert abs(fit["beta_imp"] - 2.0) < 0.2
    assert abs(fit["beta_exp"] - 0.5) < 0.15
    # the fit is a maximum: nudging either way lowers the likelihood
    implicit = [o for o in history if o.modality == "implicit"]
    labels = fixed_labels(implicit)
    best = modality_log_likelihood(implicit, labels, W, GAMMA, fit["beta_imp"])
    for delta in (-0.05, 0.05):
        assert modality_log_likelihood(implicit, labels, W, GAMMA, fit["beta_imp"] + delta) < best


def test_fit_keeps_default_without_evidence_and_respects_bounds() -> None:
    history = _synthetic(np.random.default_rng(5), beta_imp=30.0, beta_exp=1.0, steps=200)
    implicit_only = [o for o in history if o.modality == "implicit"]
    fit = fit_betas(implicit_only, W, gamma=GAMMA, bounds=(0.01, 5.0))
    assert fit["beta_exp"] == 1.0
    assert 4.9 < fit["beta_imp"] <= 5.0
