"""The learner facade the server and simulator call: config, belief, one update after a step."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.learning import pie, sharing
from app.learning.evidence import Options
from app.learning.implications import get_implication

__all__ = [
    "GP_SCOPES", "GP_VARIANCES", "LearnerConfig", "Belief", "UpdateResult", "initial_belief",
    "kept_labels", "learns_from", "update",
]

# v(o) in λ = 1 − 4v (sec. 4, appendix): "bernoulli" = μ(1 − μ), the appendix's "Derivation of
# λ" (λ = 4(μ − ½)², "small when μ is near 0.5"; spec-notes revised 2026-12-18) and what GPflow's
# Bernoulli predict_y returns as the variance; "latent" = Var[σ(f)] under the latent posterior.
GP_VARIANCES = ("bernoulli", "latent")
# Training set of P_learned: "pooled" = all of D, both collaborators (Eq. 3, spec-notes);
# "collaborator" = one classifier per collaborator on its own direct evidence.
GP_SCOPES = ("pooled", "collaborator")


@dataclass(frozen=True)
class LearnerConfig:
    """Every setting of one learner; defaults are the appendix parameter table and spec-notes."""

    learning_rate: float = 1e-4
    weight_samples: int = 10
    max_iteration: int = 1000
    convergence_threshold: float = 1e-3
    beta_R: float = 1.0
    beta_exp: float = 1.0
    beta_imp: float = 1.0
    gamma: float = 5.0
    criterion: str = "step"  # "step" ‖Δw‖ | "loglik" |Δ log L| | "grad" ‖∇‖ (tangent)
    warm_start: bool = True
    implication: str = "fixed"  # fixed|human|implied|no_prior|implied_knn|llm|llm_h|llm_b|llm_hb
    tau: float = 0.5
    signal_variance: float = 1.0
    bias_variance: float = 0.2
    knn_k: int = 5
    mc_samples: int | None = None  # None = Gauss–Hermite quadrature
    use_explicit: bool = True
    use_implicit: bool = True
    gp_variance: str = "bernoulli"  # v of λ = 1 − 4v: "bernoulli" μ(1 − μ) | "latent" Var[σ(f)]
    gp_scope: str = "pooled"  # P_learned: "pooled" one GP on D | "collaborator" one per c

    def __post_init__(self) -> None:
        if self.criterion not in pie.CRITERIA:
            raise ValueError(
                f"unknown criterion {self.criterion!r}; valid: {', '.join(pie.CRITERIA)}"
            )
        positive = ("learning_rate", "convergence_threshold", "signal_variance")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("beta_R", "beta_exp", "beta_imp", "gamma", "bias_variance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if self.weight_samples < 1 or self.max_iteration < 0 or self.knn_k < 1:
            raise ValueError("weight_samples and knn_k must be >= 1, max_iteration >= 0")
        if not 0.0 <= self.tau <= 1.0:
            raise ValueError(f"tau must lie in [0, 1], got {self.tau!r}")
        if self.gp_variance not in GP_VARIANCES:
            raise ValueError(
                f"unknown gp_variance {self.gp_variance!r}; valid: {', '.join(GP_VARIANCES)}"
            )
        if self.gp_scope not in GP_SCOPES:
            raise ValueError(f"unknown gp_scope {self.gp_scope!r}; valid: {', '.join(GP_SCOPES)}")
        if self.mc_samples is not None and self.mc_samples < 1:
            raise ValueError(f"mc_samples must be None or >= 1, got {self.mc_samples!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form, the inverse of `from_dict`."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LearnerConfig:
        """Build from a mapping; an unknown key is a ValueError naming the valid ones."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ValueError(f"unknown learner setting(s) {unknown}; valid: {', '.join(names)}")
        return cls(**dict(data))


@dataclass(frozen=True, eq=False)
class Belief:
    """PIE's non-parametric belief: k unit-norm weight samples and their last iteration counts."""

    samples: np.ndarray  # (k, d) unit-norm
    iterations: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        samples = np.array(self.samples, dtype=float, ndmin=2)
        samples.setflags(write=False)
        object.__setattr__(self, "samples", samples)
        iterations = tuple(int(i) for i in self.iterations) or (0,) * samples.shape[0]
        if len(iterations) != samples.shape[0]:
            raise ValueError(f"{samples.shape[0]} samples but {len(iterations)} iteration counts")
        object.__setattr__(self, "iterations", iterations)

    @property
    def estimate(self) -> np.ndarray:
        """ŵ: the normalised mean of the samples (spec-notes, L2 error)."""
        return pie.project(self.samples.mean(axis=0))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Belief):
            return NotImplemented
        return np.array_equal(self.samples, other.samples) and self.iterations == other.iterations

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (lists), the inverse of `from_dict`."""
        return {"samples": self.samples.tolist(), "iterations": list(self.iterations)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Belief:
        """Rebuild from `to_dict` output."""
        return cls(np.asarray(data["samples"], dtype=float), tuple(data.get("iterations", ())))


def _sphere_draws(k: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """k draws of N(0, I) projected onto the unit sphere (spec-notes, INQUIRE)."""
    return pie.project(rng.standard_normal((k, dim)))


def initial_belief(dim: int, rng: np.random.Generator, k: int = 10) -> Belief:
    """The prior belief: k N(0, I) draws projected to the unit sphere."""
    return Belief(_sphere_draws(k, dim, rng))


@dataclass(frozen=True)
class UpdateResult:
    """A new belief, the derived labels that produced it, and JSON-able diagnostics."""

    belief: Belief
    labels: list[dict[str, bool]]  # derived label per unchosen key, one dict per Options
    info: dict


def learns_from(config: LearnerConfig, o: Options) -> bool:
    """Whether `o`'s modality takes part in learning (appendix explicit-only / implicit-only)."""
    return config.use_explicit if o.modality == "explicit" else config.use_implicit


def kept_labels(config: LearnerConfig, history: Sequence[Options], labels: Sequence) -> list:
    """The labels a modality-only setting reports and learns from: {} for the other modality."""
    return [dict(lab) if learns_from(config, o) else {}
            for o, lab in zip(history, labels, strict=True)]


def update(
    config: LearnerConfig,
    history: Sequence[Options],
    belief: Belief,
    rng: np.random.Generator,
    llm: Any = None,
) -> UpdateResult:
    """Relabel the derived evidence of the whole history, then refine the belief on Eq. 1.

    Sets of a disabled modality are not learned from and report no labels ({}), but their direct
    evidence still trains P_learned: D of Eq. 3 is all direct evidence. (With implicit evidence
    alone D is all accepted and IMPLIED would equal the fixed rule, yet the appendix's
    implicit-only IMPLIED differs from it in both tasks.)
    """
    every, info = get_implication(config.implication)(history, config, rng, llm=llm)
    labels = kept_labels(config, history, every)
    if "fallbacks" in info:  # LLM answers left to the fixed rule: only for labels kept
        kept = {"Robot": config.use_explicit, "Human": config.use_implicit}
        info = {**info, "fallbacks": [f for f in info["fallbacks"] if kept.get(f["agent"], True)]}
    used = [i for i, o in enumerate(history) if learns_from(config, o)]
    subset = [history[i] for i in used]
    sub_labels = [labels[i] for i in used]
    dim = belief.samples.shape[1]
    arrays = pie.pack(subset, sub_labels, config.beta_exp, config.beta_imp, config.gamma, dim)
    if config.warm_start:
        start = belief.samples
    else:
        start = _sphere_draws(belief.samples.shape[0], dim, rng)
    def refine() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return pie.refine(arrays, start, config.learning_rate, config.max_iteration,
                          config.convergence_threshold, config.criterion)

    if config.warm_start:  # deterministic: replays of the same sets from the same belief share it
        samples, iterations, loglik = sharing.memo("pie", lambda: sharing.digest(
            arrays.r_goal, arrays.phi, arrays.accepted, arrays.valid, arrays.beta,
            arrays.gamma, start, config.learning_rate, config.max_iteration,
            config.convergence_threshold, config.criterion), refine)
    else:
        samples, iterations, loglik = refine()
    info = {
        **info,
        "n_sets": arrays.n_sets,
        "loglik": loglik.tolist(),
        "iterations": iterations.tolist(),
    }
    return UpdateResult(Belief(samples, tuple(iterations.tolist())), labels, info)
