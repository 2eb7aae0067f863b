"""Leave-one-participant-out choice of the GP and KNN hyperparameters (appendix, GP details).

In each fold one participant is held out; the OTHER participants are split 80/20 into training
and validation participants. Each candidate θ labels the validation participants' unchosen actions
with a classifier fit on the pooled direct evidence, and is scored by F1 against the validation
participants' own implication labels. The best θ is then used for the held-out participant.
The held-out participant's data (labels or direct evidence) never enters the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import product

import numpy as np

from app.evaluation.traces import Trace
from app.learning.evidence import Options
from app.learning.gp import zscore_fit
from app.learning.implication import (
    Queries,
    direct_evidence,
    get_implication,
    gp_moments,
    mixture,
    nearest,
    unchosen_queries,
)
from app.learning.learner import LearnerConfig, kept_labels, learns_from
from app.learning.metrics import binary_f1, f1_score, human_labels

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


def _flat_f1(decisions: np.ndarray, human: np.ndarray) -> float:
    """`metrics.f1_score` on flat rows: derived decisions vs participant labels (−1 = none)."""
    labelled = human >= 0
    if not labelled.any():
        return float("nan")
    d, h = decisions[labelled], human[labelled] == 1
    return binary_f1(int(np.sum(d & h)), int(np.sum(d & ~h)), int(np.sum(~d & h)))


@dataclass
class Fold:
    """One fold's data, shared by every variant, method and θ scored on it (issue 12).

    D is the pooled direct evidence of the training participants then the validation sets'
    (every modality, Eq. 3); the queries are every unchosen action of the validation sets with
    direct evidence, so a variant scores the rows of the modalities it learns from.
    """

    Z: np.ndarray
    y: np.ndarray
    held: list[Options]
    queries: Queries
    human: np.ndarray  # (m,) the participant's label of each query row: 1, 0, or −1 (none)
    _moments: dict = field(default_factory=dict)
    _order: np.ndarray | None = None

    @classmethod
    def build(cls, train: list[Trace], validation: list[Trace],
              direct: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> Fold:
        """The fold of `train` and `validation`; `direct` caches each trace's (Z, y)."""
        cache = {} if direct is None else direct

        def evidence(t: Trace) -> tuple[np.ndarray, np.ndarray]:
            if t.participant not in cache:
                cache[t.participant] = direct_evidence(t.history)
            return cache[t.participant]

        parts = [evidence(t) for t in (*train, *validation)]
        parts = [(Z, y) for Z, y in parts if y.size]
        held = [o for t in validation for o in t.history]
        queries = unchosen_queries(held)
        if parts:
            Z, y = np.vstack([Z for Z, _ in parts]), np.concatenate([y for _, y in parts])
        else:
            Z, y = np.zeros((0, queries.Z.shape[1])), np.zeros(0, dtype=bool)
        human = [int(given[o.keys[i]]) if o.keys[i] in given else -1
                 for (o, others), given in zip(queries.rows, human_labels(held), strict=True)
                 for i in others]
        return cls(Z, y, held, queries, np.array(human, dtype=int))

    def kept_rows(self, config: LearnerConfig) -> np.ndarray:
        """The query rows of the sets `config` learns from (a modality-only variant: its own)."""
        return np.repeat([learns_from(config, o) for o, _ in self.queries.rows],
                         [len(others) for _, others in self.queries.rows]).astype(bool)

    def _gp(self, config: LearnerConfig, rows: np.ndarray, seed: int) -> tuple:
        """μ, v of the learner's GP P_learned at the kept rows (quadrature: fitted once per θ)."""
        rng = np.random.default_rng([seed, 8])
        if config.mc_samples is not None:  # MC draws depend on the rows asked: never shared
            return gp_moments(self.Z, self.y, config, rng)(self.queries.Z[rows])
        key = (config.signal_variance, config.bias_variance, config.gp_variance)
        if key not in self._moments:
            self._moments[key] = gp_moments(self.Z, self.y, config, rng)(self.queries.Z)
        mu, v = self._moments[key]
        return mu[rows], v[rows]

    def _knn_order(self, kmax: int) -> np.ndarray:
        """The `kmax` nearest z-scored training rows of every query row (ties: earlier first)."""
        if self._order is None or self._order.shape[1] < kmax:
            mean, scale = zscore_fit(self.Z)
            train_z, q = (self.Z - mean) / scale, (self.queries.Z - mean) / scale
            self._order = nearest(train_z, q, kmax)
        return self._order

    def scores(self, config: LearnerConfig, grid: tuple[dict, ...], seed: int
               ) -> tuple[float, ...]:
        """Validation F1 of `config` with each grid entry (`validation_f1`, batched)."""
        rows = self.kept_rows(config)
        y = self.y
        if y.size == 0 or y.all() or not y.any() or not rows.any():
            labels = kept_labels(config, self.held,
                                 get_implication("fixed")(self.held, config, None)[0])
            score = f1_score(labels, human_labels(self.held))
            return tuple(score for _ in grid)
        method, human = config.implication, self.human[rows]
        p_fixed = self.queries.p_fixed[rows]
        if method == "implied_knn":
            kmax = min(max(int(g["knn_k"]) for g in grid), y.size)
            order = self._knn_order(kmax)[rows]
            moments = []
            for g in grid:
                mu = y[order[:, :min(int(g["knn_k"]), y.size)]].mean(axis=1)
                moments.append((mu, mu * (1.0 - mu)))
        else:
            moments = [self._gp(replace(config, **g), rows, seed) for g in grid]
        out = []
        for mu, v in moments:
            p = mu if method == "no_prior" else mixture(p_fixed, mu, v)
            out.append(_flat_f1(p > config.tau, human))
        return tuple(out)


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
    return Fold.build(train, validation).scores(config, grid, seed)


def _selection(method: str, held_out: str, split: tuple[tuple[str, ...], tuple[str, ...]],
               scores: tuple[float, ...], task: str) -> Selection:
    """The best-scoring grid entry (ties: first in grid order) and the record of the choice."""
    finite = np.nan_to_num(np.asarray(scores, dtype=float), nan=-1.0)
    chosen = dict(TUNED[method][int(np.argmax(finite))])
    return Selection(held_out, method, *split, chosen, scores, task=task)


def select_folds(
    held_outs: list[str], traces: list[Trace], configs: list[LearnerConfig], seed: int = 0
) -> list[list[Selection]]:
    """Per config, the choice for each held-out participant, from the others only.

    One `Fold` per held-out participant serves every config (variants and methods), so its D,
    queries, GP fits per θ and KNN neighbours are computed once (issue 12).
    """
    by_id = {t.participant: t for t in traces}
    direct: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    out: list[list[Selection]] = [[] for _ in configs]
    for held_out in held_outs:
        split = split_others(list(by_id), held_out, seed)
        train, val = ([by_id[p] for p in part] for part in split)
        fold = None
        for chosen, config in zip(out, configs, strict=True):
            grid = TUNED[config.implication]
            if config.gp_scope != "pooled":  # one classifier per collaborator: entry by entry
                scores = tuple(validation_f1(replace(config, **g), train, val, seed)
                               for g in grid)
            else:
                fold = fold or Fold.build(train, val, direct)
                scores = fold.scores(config, grid, seed)
            chosen.append(_selection(config.implication, held_out, split, scores,
                                     traces[0].task))
    return out


def select(
    method: str, held_out: str, traces: list[Trace], base: LearnerConfig, seed: int = 0
) -> Selection:
    """Choose `method`'s hyperparameters for `held_out` from the other participants only."""
    return select_folds([held_out], traces, [replace(base, implication=method)], seed)[0][0]
