"""Leave-one-participant-out choice of the GP and KNN hyperparameters (appendix, GP details).

In each fold one participant is held out; the OTHER participants are split 80/20 into training
and validation participants. Each candidate θ labels the validation participants' unchosen actions
with a classifier fit on the pooled direct evidence, and is scored by F1 against the validation
participants' own implication labels. The best θ is then used for the held-out participant.
The held-out participant's data (labels or direct evidence) never enters the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import product

import numpy as np

from app.evaluation.traces import Trace
from app.learning.evidence import Options
from app.learning.gp import zscore_fit
from app.learning.implication import (
    direct_evidence,
    get_implication,
    mixture,
    shared_gp_moments,
    split_labels,
    unchosen_queries,
)
from app.learning.learner import LearnerConfig, kept_labels, learns_from
from app.learning.metrics import f1_score, human_labels

# Appendix "GP Hyperparameter Search": σ_l² × σ_b² grid (25 settings) and KNN k (app. KNN).
SIGNAL_VARIANCES = (0.25, 0.5, 1.0, 2.0, 4.0)
BIAS_VARIANCES = (0.05, 0.1, 0.2, 0.5, 1.0)
GP_GRID = tuple(
    {"signal_variance": s, "bias_variance": b}
    for s, b in product(SIGNAL_VARIANCES, BIAS_VARIANCES)
)
KNN_GRID = tuple({"knn_k": k} for k in (3, 5, 7, 9))
TUNED = {"implied": GP_GRID, "no_prior": GP_GRID, "implied_knn": KNN_GRID}
VALIDATION_FRACTION = 0.2


@dataclass(frozen=True)
class Selection:
    """The hyperparameters chosen for one held-out participant, and why."""

    held_out: str
    method: str
    train: tuple[str, ...]
    validation: tuple[str, ...]
    chosen: dict
    scores: tuple[float, ...]  # validation F1 per grid entry, grid order
    task: str = ""
    variant: str = ""

    def to_dict(self) -> dict:
        """JSON-able record."""
        return {
            "held_out": self.held_out,
            "method": self.method,
            "train": list(self.train),
            "validation": list(self.validation),
            "chosen": self.chosen,
            "scores": [None if np.isnan(s) else s for s in self.scores],
            "task": self.task,
            "variant": self.variant,
        }


def split_others(
    participants: list[str], held_out: str, seed: int
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """80/20 train/validation split of everyone except `held_out`, seeded per fold."""
    others = sorted(p for p in participants if p != held_out)
    fold = sorted(participants).index(held_out)
    order = np.random.default_rng([seed, 7, fold]).permutation(len(others))
    n_val = max(1, int(round(VALIDATION_FRACTION * len(others)))) if len(others) > 1 else 0
    val = tuple(sorted(others[i] for i in order[:n_val]))
    train = tuple(sorted(others[i] for i in order[n_val:]))
    return train, val


def direct_only(o: Options) -> Options:
    """`o` reduced to its chosen action: the same direct evidence, nothing left to relabel.

    Training participants contribute only direct evidence to the classifier, so their sets are
    shrunk to the chosen action; the implication model then relabels validation sets only.
    """
    i = o.chosen
    return replace(o, keys=(o.keys[i],), r_goal=o.r_goal[i:i + 1], phi=o.phi[i:i + 1],
                   chosen=0, human_labels=None)


def validation_f1(
    config: LearnerConfig, train: list[Trace], validation: list[Trace], seed: int
) -> float:
    """F1 on the validation participants' labels of a classifier fit on the pooled evidence."""
    pooled = [direct_only(o) for t in train for o in t.history if o.direct is not None]
    held = [o for t in validation for o in t.history]
    labels, _ = get_implication(config.implication)(
        pooled + held, config, np.random.default_rng([seed, 8])
    )
    return f1_score(kept_labels(config, held, labels[len(pooled):]), human_labels(held))


def _validation_sets(config: LearnerConfig, train: list[Trace], validation: list[Trace]):
    """D (pooled direct evidence, every modality) and the validation sets' queries.

    A set of a modality the variant does not learn from is not relabelled (no query rows).
    """
    pooled = [direct_only(o) for t in train for o in t.history if o.direct is not None]
    held = [o for t in validation for o in t.history]
    Z, y = direct_evidence(pooled + held)
    return Z, y, held, unchosen_queries(held, keep=lambda o: learns_from(config, o))


def grid_scores(
    config: LearnerConfig, grid: tuple[dict, ...], train: list[Trace],
    validation: list[Trace], seed: int,
) -> tuple[float, ...]:
    """`validation_f1` for every grid entry at once: one batched prediction per θ.

    Same model as the learner's implication functions (its GP, KNN, z-scoring and Eq. 4
    mixture); `tests/evaluation` checks it equals `validation_f1` entry by entry.
    """
    if config.gp_scope != "pooled":
        # one classifier per collaborator (GP or KNN): no batched form, score entry by entry
        return tuple(validation_f1(replace(config, **g), train, validation, seed) for g in grid)
    Z, y, held, queries = _validation_sets(config, train, validation)
    Q = queries.Z
    human = human_labels(held)
    if y.size == 0 or y.all() or not y.any() or Q.shape[0] == 0:
        labels = kept_labels(config, held, get_implication("fixed")(held, config, None)[0])
        return tuple(f1_score(labels, human) for _ in grid)
    method = config.implication
    if method == "implied_knn":
        mean, scale = zscore_fit(Z)
        train_z, q = (Z - mean) / scale, (Q - mean) / scale
        kmax = min(max(int(g["knn_k"]) for g in grid), train_z.shape[0])
        order = np.vstack([  # chunks keep the (m, n, d) difference array small
            np.argsort(((q[a:a + 128, None, :] - train_z[None, :, :]) ** 2).sum(axis=2),
                       axis=1, kind="stable")[:, :kmax]  # ties: earlier evidence first
            for a in range(0, q.shape[0], 128)
        ])
        moments = []
        for g in grid:
            k = min(int(g["knn_k"]), train_z.shape[0])
            mu = y[order[:, :k]].mean(axis=1)
            moments.append((mu, mu * (1.0 - mu)))
    else:
        moments = [shared_gp_moments(Z, y, replace(config, **g), np.random.default_rng([seed, 8]),
                                     Q) for g in grid]  # the learner's own P_learned (GP rule)
    scores = []
    for mu, v in moments:
        p = mu if method == "no_prior" else mixture(queries.p_fixed, mu, v)
        scores.append(f1_score(split_labels(queries, p > config.tau), human))
    return tuple(scores)


def select(
    method: str, held_out: str, traces: list[Trace], base: LearnerConfig, seed: int = 0
) -> Selection:
    """Choose `method`'s hyperparameters for `held_out` from the other participants only."""
    grid = TUNED[method]
    by_id = {t.participant: t for t in traces}
    train, val = split_others(list(by_id), held_out, seed)
    config = replace(base, implication=method)
    scores = grid_scores(config, grid, [by_id[p] for p in train], [by_id[p] for p in val], seed)
    finite = np.nan_to_num(np.asarray(scores, dtype=float), nan=-1.0)
    chosen = dict(grid[int(np.argmax(finite))])  # ties -> first in grid order
    return Selection(held_out, method, train, val, chosen, scores, task=traces[0].task)


def select_all(
    method: str, traces: list[Trace], base: LearnerConfig, seed: int = 0
) -> list[Selection]:
    """`select` for every participant of one task in turn (one job: the traces travel once)."""
    return [select(method, t.participant, traces, base, seed) for t in traces]
