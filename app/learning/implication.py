"""Implication models: how derived evidence (unchosen actions) is labelled accepted or rejected.

Every model has one signature, ``label(history, config, rng, llm=None) -> (labels, info)``, with one
dict {unchosen key: accepted?} per `Options` ({} for a set without direct evidence) and a JSON-able
`info`. The registry (app.learning.implications, whose names this module re-exports) selects a model
by name; this module registers the built-in ones.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.learning import sharing
from app.learning.evidence import Options
from app.learning.gp import LinearGPClassifier, zscore_fit
from app.learning.implications import (
    LLM_NAMES,
    ImplicationModel,
    get_implication,
    implication_names,
    register,
)

__all__ = [
    "Labels",
    "ImplicationModel",
    "LLM_NAMES",
    "register",
    "get_implication",
    "implication_names",
    "fixed_labels",
    "direct_evidence",
    "mixture",
    "gp_moments",
    "Queries",
    "unchosen_queries",
    "split_labels",
]

Labels = list[dict[str, bool]]


def _fixed_one(o: Options) -> dict[str, bool]:
    """Sec. 2 rule: unchosen actions get the opposite of the chosen action's label."""
    if o.direct is None:
        return {}
    return {key: not o.direct for key in o.unchosen}


def fixed_labels(history: Sequence[Options]) -> Labels:
    """The fixed rule (PIE, INQUIRE) for every feedback set of `history`."""
    return [_fixed_one(o) for o in history]


def fixed(history, config, rng, llm=None):  # noqa: ANN001, ARG001 - shared signature
    """`fixed`: the standard implication rule of sec. 2, both modalities."""
    return fixed_labels(history), {"model": "fixed"}


def human(history, config, rng, llm=None):  # noqa: ANN001, ARG001 - shared signature
    """`human`: the participant's own labels (the oracle); a missing label falls back to fixed."""
    labels: Labels = []
    missing = 0
    for o in history:
        rule = _fixed_one(o)
        given = o.human_labels or {}
        missing += sum(key not in given for key in rule)
        labels.append({key: bool(given.get(key, value)) for key, value in rule.items()})
    return labels, {"model": "human", "missing_human_labels": missing}


def observation_features(o: Options) -> np.ndarray:
    """z(o) = [R_goal_c(s, a), φ_c(s, a)] for every feasible action of `o` (sec. 4), (n, d + 1)."""
    return o.z


def direct_evidence(history: Sequence[Options]) -> tuple[np.ndarray, np.ndarray]:
    """D of Eq. 3 as a training set: z of every chosen action with feedback, and its label."""
    rows = [o for o in history if o.direct is not None]
    if not rows:
        return np.zeros((0, 0)), np.zeros(0, dtype=bool)
    Z = np.array([observation_features(o)[o.chosen] for o in rows])
    return Z, np.array([bool(o.direct) for o in rows])


def mixture(p_fixed: np.ndarray, mu: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Eq. 4 with λ = 1 − 4v (appendix): (1 − λ) P_fixed + λ P_learned."""
    lam = np.clip(1.0 - 4.0 * np.asarray(v, float), 0.0, 1.0)
    return (1.0 - lam) * np.asarray(p_fixed, float) + lam * np.asarray(mu, float)


Moments = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Queries:
    """Every unchosen observation of a history, flattened for one batched prediction."""

    rows: list[tuple[Options, list[int]]]  # per set: the indices of its unchosen actions
    Z: np.ndarray  # (m, d + 1) z of every query row, set by set
    p_fixed: np.ndarray  # (m,) P_Fixed = I(y' ≠ +) for a ≠ a' (sec. 4)


def unchosen_queries(
    history: Sequence[Options], keep: Callable[[Options], bool] = lambda o: True
) -> Queries:
    """The observations to label: unchosen actions of each set with direct evidence (and `keep`)."""
    rows = [(o, o.unchosen_index if o.direct is not None and keep(o) else []) for o in history]
    width = observation_features(history[0]).shape[1] if history else 0
    Z = np.vstack([o.unchosen_z for o, others in rows if others] or [np.zeros((0, width))])
    p_fixed = np.repeat([0.0 if o.direct else 1.0 for o, _ in rows],
                        [len(others) for _, others in rows])
    return Queries(rows, Z, p_fixed)


def split_labels(queries: Queries, accepted: np.ndarray) -> Labels:
    """Per set, {unchosen key: accepted?} from the flat decisions (in `queries.Z`'s order)."""
    flat = np.asarray(accepted, dtype=bool).tolist()
    labels: Labels = []
    start = 0
    for o, others in queries.rows:
        if others:
            end = start + len(others)
            labels.append(dict(zip(o.unchosen, flat[start:end], strict=True)))
            start = end
        else:
            labels.append({})
    return labels


def _relabel(
    history: Sequence[Options], moments: Moments, tau: float, use_prior: bool
) -> Labels:
    """Label every unchosen action of the whole history from P of Eq. 4 (> τ means accepted).

    All unchosen observations are scored in one call of `moments`, then split per set.
    """
    queries = unchosen_queries(history)
    if queries.Z.shape[0] == 0:
        return [{} for _ in history]
    mu, v = moments(queries.Z)
    p = mixture(queries.p_fixed, mu, v) if use_prior else mu
    return split_labels(queries, p > tau)


def _learned(history, config, rng, moments_for, model: str, use_prior: bool):  # noqa: ANN001
    """Fit P_learned on D and relabel; D lacking a label class leaves P undefined: fixed.

    `config.gp_scope` "pooled" (spec-notes): one classifier on the direct evidence of both
    collaborators; "collaborator": one per collaborator, each on its own direct evidence and
    labelling only its own sets (the human's implicit evidence is all accepted, so its sets keep
    the fixed rule).
    """
    if getattr(config, "gp_scope", "pooled") == "pooled":
        return _learned_on(history, config, rng, moments_for, model, use_prior)
    labels: Labels = [{} for _ in history]
    info: dict[str, Any] = {"model": model, "n_direct": 0, "n_accepted": 0, "fitted": False}
    for who in dict.fromkeys(o.collaborator for o in history):
        idx = [i for i, o in enumerate(history) if o.collaborator == who]
        part, sub = _learned_on([history[i] for i in idx], config, rng, moments_for, model,
                                use_prior)
        for i, lab in zip(idx, part, strict=True):
            labels[i] = lab
        info["n_direct"] += sub["n_direct"]
        info["n_accepted"] += sub["n_accepted"]
        info["fitted"] = bool(info["fitted"] or sub["fitted"])
        info[f"fitted_{who}"] = sub["fitted"]
    return labels, info


def _learned_on(history, config, rng, moments_for, model: str, use_prior: bool):  # noqa: ANN001
    """`_learned` with one classifier on all of `history`'s direct evidence."""
    Z, y = direct_evidence(history)
    info: dict[str, Any] = {"model": model, "n_direct": int(y.size), "n_accepted": int(y.sum())}
    if y.size == 0 or y.all() or not y.any():
        return fixed_labels(history), {**info, "fitted": False}
    if moments_for is gp_moments:
        def moments(query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return shared_gp_moments(Z, y, config, rng, query)
    else:
        moments = moments_for(Z, y, config, rng)
    labels = _relabel(history, moments, config.tau, use_prior)
    return labels, {**info, "fitted": True}


def gp_moments(Z, y, config, rng) -> Moments:  # noqa: ANN001
    """μ, v of σ(f) from the linear GP fitted on D (v per `config.gp_variance`)."""
    gp = LinearGPClassifier(
        config.signal_variance, config.bias_variance, config.mc_samples, random_state=rng
    ).fit(Z, y)
    if getattr(config, "gp_variance", "bernoulli") == "latent":
        return gp.probability_moments

    def bernoulli(query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # appendix: v ≈ μ(1 − μ), so λ = 1 − 4v = 4(μ − ½)²
        mu = gp.probability_moments(query)[0]
        return mu, mu * (1.0 - mu)

    return bernoulli


def shared_gp_moments(Z, y, config, rng, query):  # noqa: ANN001, ANN201
    """`gp_moments(Z, y, config, rng)(query)`, fitted once per data inside `sharing.shared()`.

    With quadrature (mc_samples None) the moments do not depend on `rng`, so replays of the
    same evidence under other methods, variants or τ reuse the fit (issue 12).
    """
    def compute() -> tuple[np.ndarray, np.ndarray]:
        return gp_moments(Z, y, config, rng)(query)

    if config.mc_samples is not None:
        return compute()
    return sharing.memo("gp", lambda: sharing.digest(
        Z, y, query, config.signal_variance, config.bias_variance, config.gp_variance), compute)


def nearest(train: np.ndarray, query: np.ndarray, k: int) -> np.ndarray:
    """Indices of the `k` nearest `train` rows of each `query` row, nearest first (ties: earlier).

    Equal to ``np.argsort(squared distances, kind="stable")[:, :k]``, but over the distinct rows
    only: the features are discrete, so a study's thousands of rows repeat a few hundred (issue
    12). Distances are computed by the same expression, so ties fall exactly as in the full sort.
    """
    n = train.shape[0]
    k = min(int(k), n)
    if query.shape[0] == 0 or k == 0:
        return np.zeros((query.shape[0], k), dtype=int)
    rows, inverse = np.unique(train, axis=0, return_inverse=True)
    qrows, qinverse = np.unique(query, axis=0, return_inverse=True)
    dist = ((qrows[:, None, :] - rows[None, :, :]) ** 2).sum(axis=2)  # (distinct q, distinct t)
    inverse, qinverse = inverse.ravel(), qinverse.ravel()
    by_row = np.argsort(inverse, kind="stable")  # train indices grouped by distinct row, in order
    starts = np.searchsorted(inverse[by_row], np.arange(rows.shape[0]))
    counts = np.bincount(inverse, minlength=rows.shape[0])
    out = np.empty((qrows.shape[0], k), dtype=int)
    for u, d in enumerate(dist):
        ranked = np.argsort(d, kind="stable")
        reach = np.searchsorted(np.cumsum(counts[ranked]), k)  # rows needed to hold k indices
        cut = d[ranked[reach]]
        near = np.flatnonzero(d <= cut)  # every row at most as far as the k-th index's row
        idx = np.concatenate([by_row[starts[r]:starts[r] + counts[r]] for r in near])
        out[u] = idx[np.lexsort((idx, d[inverse[idx]]))][:k]
    return out[qinverse]


def _knn_moments(Z, y, config, rng) -> Moments:  # noqa: ANN001, ARG001
    """μ = fraction of the k nearest z-scored neighbours accepted, v = μ(1 − μ) (appendix KNN)."""
    mean, scale = zscore_fit(Z)
    train = (Z - mean) / scale
    k = min(int(config.knn_k), train.shape[0])

    def moments(query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mu = y[nearest(train, (query - mean) / scale, k)].mean(axis=1)
        return mu, mu * (1.0 - mu)

    return moments


def implied(history, config, rng, llm=None):  # noqa: ANN001, ARG001 - shared signature
    """`implied`: Eq. 4, GP P_learned mixed with the fixed prior, whole history relabelled."""
    return _learned(history, config, rng, gp_moments, "implied", use_prior=True)


def no_prior(history, config, rng, llm=None):  # noqa: ANN001, ARG001 - shared signature
    """`no_prior`: the GP alone (λ = 1), the paper's ablation."""
    return _learned(history, config, rng, gp_moments, "no_prior", use_prior=False)


def implied_knn(history, config, rng, llm=None):  # noqa: ANN001, ARG001 - shared signature
    """`implied_knn`: Eq. 4 with a KNN P_learned (appendix "simpler learned classifier")."""
    return _learned(history, config, rng, _knn_moments, "implied_knn", use_prior=True)


for _name, _fn in {
    "fixed": fixed,
    "human": human,
    "implied": implied,
    "no_prior": no_prior,
    "implied_knn": implied_knn,
}.items():
    register(_name, _fn)
