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

from app.evaluation.curves import f1_or_nan
from app.evaluation.traces import Trace, human_labels
from app.learning.implication import get_implication
from app.learning.learner import LearnerConfig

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

    def to_dict(self) -> dict:
        """JSON-able record."""
        return {
            "held_out": self.held_out,
            "method": self.method,
            "train": list(self.train),
            "validation": list(self.validation),
            "chosen": self.chosen,
            "scores": [None if np.isnan(s) else s for s in self.scores],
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


def validation_f1(
    config: LearnerConfig, train: list[Trace], validation: list[Trace], seed: int
) -> float:
    """F1 on the validation participants' labels of a classifier fit on the pooled evidence."""
    pooled = [o for t in train for o in t.history]
    held = [o for t in validation for o in t.history]
    labels, _ = get_implication(config.implication)(
        pooled + held, config, np.random.default_rng([seed, 8])
    )
    return f1_or_nan(labels[len(pooled):], human_labels(held))


def select(
    method: str, held_out: str, traces: list[Trace], base: LearnerConfig, seed: int = 0
) -> Selection:
    """Choose `method`'s hyperparameters for `held_out` from the other participants only."""
    grid = TUNED[method]
    by_id = {t.participant: t for t in traces}
    train, val = split_others(list(by_id), held_out, seed)
    config = replace(base, implication=method)
    scores = tuple(
        validation_f1(
            replace(config, **g), [by_id[p] for p in train], [by_id[p] for p in val], seed
        )
        for g in grid
    )
    finite = np.nan_to_num(np.asarray(scores, dtype=float), nan=-1.0)
    chosen = dict(grid[int(np.argmax(finite))])  # ties -> first in grid order
    return Selection(held_out, method, train, val, chosen, scores)
