"""Participant rationality β_imp, β_exp fitted on a practice task (Study B, appendix pizza).

In the practice task the preference is known (cheese before sauce), so Eq. 1 with w fixed at that
preference is a likelihood of β alone. log L separates by modality, so each β is a bounded scalar
maximisation over that modality's feedback sets (scipy's bounded Brent method).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import minimize_scalar

from app.learning import pie
from app.learning.evidence import Options
from app.learning.implication import fixed_labels

__all__ = ["fit_betas", "modality_log_likelihood"]

DEFAULT_BOUNDS = (0.01, 20.0)


def modality_log_likelihood(
    history: Sequence[Options],
    labels: Sequence[dict[str, bool]],
    w: np.ndarray,
    gamma: float,
    beta: float,
) -> float:
    """log L of Eq. 1 at fixed `w` with every set's β_m set to `beta`."""
    arrays = pie.pack(history, labels, beta, beta, gamma, dim=len(w))
    return float(pie.log_likelihood(arrays, w)[0])


def _fit_one(
    history: Sequence[Options],
    labels: Sequence[dict[str, bool]],
    w: np.ndarray,
    gamma: float,
    bounds: tuple[float, float],
    default: float,
) -> float:
    """ML β for one modality's sets; `default` when they carry no information."""
    arrays = pie.pack(history, labels, 1.0, 1.0, gamma, dim=len(w))
    if arrays.n_sets == 0:
        return default

    def negative(beta: float) -> float:
        scaled = pie.FeedbackArrays(
            arrays.r_goal, arrays.phi, arrays.accepted, arrays.valid,
            np.full(arrays.n_sets, beta), arrays.gamma,
        )
        return -float(pie.log_likelihood(scaled, w)[0])

    result = minimize_scalar(negative, bounds=bounds, method="bounded", options={"xatol": 1e-6})
    return float(result.x)


def fit_betas(
    history: Sequence[Options],
    w: np.ndarray,
    gamma: float = 5.0,
    labels: Sequence[dict[str, bool]] | None = None,
    bounds: tuple[float, float] = DEFAULT_BOUNDS,
    default: float = 1.0,
) -> dict[str, float]:
    """ML estimates {"beta_imp", "beta_exp"} (ready for ``dataclasses.replace(config, **fit)``).

    `labels` default to the fixed rule, which makes the implicit term the Boltzmann choice
    likelihood of the human's actions and the explicit term a Bernoulli likelihood of the button.
    A modality without informative sets keeps `default` (the appendix table's 1.0).
    """
    w = np.asarray(w, float)
    labels = fixed_labels(history) if labels is None else list(labels)
    fits = {}
    for modality, name in (("implicit", "beta_imp"), ("explicit", "beta_exp")):
        rows = [i for i, o in enumerate(history) if o.modality == modality]
        subset = [history[i] for i in rows]
        sub_labels = [labels[i] for i in rows]
        fits[name] = _fit_one(subset, sub_labels, w, gamma, bounds, default)
    return fits
