"""PIE (sec. 2, Eq. 1): Boltzmann likelihood of the accepted sets and the belief refinement loop.

A feedback set is one `Options` with a label for every feasible action (direct for the chosen one,
derived for the rest). Eq. 1, per set: P(f⁺|w) = Σ_{a∈f⁺} B_m(s,a) / Σ_{a∈f⁺∪f⁻} B_m(s,a) with
B_m(s,a) = exp(β_m (R_goal_c(s,a) + γ w·φ_c(s,a))). Every set of the history is packed once into
padded (N, A) arrays so the log-likelihood and gradient of all k samples are two matrix products.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.learning.evidence import Options

__all__ = [
    "CRITERIA",
    "FeedbackArrays",
    "pack",
    "log_likelihood",
    "value_and_gradient",
    "refine",
    "project",
]

CRITERIA = ("step", "loglik", "grad")


@dataclass(frozen=True)
class FeedbackArrays:
    """The history's feedback sets, padded to A = the largest feasible set; N sets, d features."""

    r_goal: np.ndarray  # (N, A) R_goal_c(s, a), 0 on padding
    phi: np.ndarray  # (N, A, d) φ_c(s, a), 0 on padding
    accepted: np.ndarray  # (N, A) bool: a ∈ f⁺
    valid: np.ndarray  # (N, A) bool: a ∈ f⁺ ∪ f⁻ (not padding)
    beta: np.ndarray  # (N,) β_m of each set's modality
    gamma: float

    @property
    def n_sets(self) -> int:
        """N, the number of informative feedback sets."""
        return int(self.r_goal.shape[0])

    @property
    def dim(self) -> int:
        """d, the preference feature dimension."""
        return int(self.phi.shape[2])


def _accepted_mask(o: Options, labels: dict[str, bool]) -> np.ndarray:
    """f⁺ membership of each feasible action: direct label if chosen, else the derived one."""
    mask = np.empty(len(o.keys), dtype=bool)
    for i, key in enumerate(o.keys):
        if i == o.chosen:
            mask[i] = bool(o.direct)
        elif key in labels:
            mask[i] = bool(labels[key])
        else:
            raise ValueError(f"no derived label for {key!r} at t={o.t} ({o.collaborator})")
    return mask


def pack(
    history: Sequence[Options],
    labels: Sequence[dict[str, bool]],
    beta_exp: float,
    beta_imp: float,
    gamma: float,
    dim: int | None = None,
) -> FeedbackArrays:
    """Pad the informative feedback sets of `history` into arrays (the F of Eq. 1).

    Skipped: sets without direct evidence (direct is None), sets with an empty f⁺ (P = 0 whatever w,
    a constant -inf carrying no gradient) and sets with an empty f⁻ (P = 1, a constant 0).
    """
    if len(history) != len(labels):
        raise ValueError(f"{len(history)} feedback sets but {len(labels)} label dicts")
    kept: list[tuple[Options, np.ndarray]] = []
    for o, lab in zip(history, labels, strict=True):
        if o.direct is None:
            continue
        mask = _accepted_mask(o, lab)
        if mask.any() and not mask.all():
            kept.append((o, mask))
    if dim is None:
        dim = history[0].phi.shape[1] if history else 0
    n, width = len(kept), max((len(o.keys) for o, _ in kept), default=0)
    r_goal = np.zeros((n, width))
    phi = np.zeros((n, width, dim))
    accepted = np.zeros((n, width), dtype=bool)
    valid = np.zeros((n, width), dtype=bool)
    beta = np.empty(n)
    for row, (o, mask) in enumerate(kept):
        size = len(o.keys)
        r_goal[row, :size], phi[row, :size], accepted[row, :size] = o.r_goal, o.phi, mask
        valid[row, :size] = True
        beta[row] = beta_exp if o.modality == "explicit" else beta_imp
    return FeedbackArrays(r_goal, phi, accepted, valid, beta, float(gamma))


def _masked_softmax(u: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Softmax over axis 1 restricted to `mask`, and its log-normaliser; u is (N, A, k)."""
    shifted = np.where(mask[:, :, None], u, -np.inf)
    top = shifted.max(axis=1, keepdims=True)
    e = np.exp(shifted - top)
    total = e.sum(axis=1, keepdims=True)
    return e / total, (np.log(total) + top)[:, 0, :]


def value_and_gradient(arrays: FeedbackArrays, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log L(w) of Eq. 1 and its gradient for each row of `w` (k, d): shapes (k,), (k, d)."""
    w = np.atleast_2d(np.asarray(w, float))
    k = w.shape[0]
    if arrays.n_sets == 0:
        return np.zeros(k), np.zeros_like(w)
    n, width, d = arrays.phi.shape
    scaled_phi = (arrays.beta[:, None, None] * arrays.gamma * arrays.phi).reshape(n * width, d)
    # u[n, a, j] = β_m (R_goal + γ w_j·φ), Eq. 1's exponent
    u = (arrays.beta[:, None] * arrays.r_goal)[:, :, None] + (scaled_phi @ w.T).reshape(n, width, k)
    p_acc, lse_acc = _masked_softmax(u, arrays.accepted)
    p_all, lse_all = _masked_softmax(u, arrays.valid)
    value = (lse_acc - lse_all).sum(axis=0)
    # ∂/∂w log P(f⁺|w) = β_m γ (E_{f⁺}[φ] − E_{f⁺∪f⁻}[φ]) under the Boltzmann weights
    coef = (p_acc - p_all).reshape(n * width, k)
    return value, (scaled_phi.T @ coef).T


def log_likelihood(arrays: FeedbackArrays, w: np.ndarray) -> np.ndarray:
    """log L(w) of Eq. 1 for each row of `w`."""
    return value_and_gradient(arrays, w)[0]


def project(w: np.ndarray) -> np.ndarray:
    """Rows of `w` scaled onto the unit sphere (a zero row stays zero)."""
    norm = np.linalg.norm(w, axis=-1, keepdims=True)
    return np.divide(w, norm, out=np.zeros_like(w, dtype=float), where=norm > 0)


def _tangent_norm(w: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """‖∇‖ on the sphere: the radial part of the gradient cannot vanish under ‖w‖ = 1."""
    radial = np.sum(w * grad, axis=1, keepdims=True) * w
    return np.linalg.norm(grad - radial, axis=1)


def refine(
    arrays: FeedbackArrays,
    start: np.ndarray,
    learning_rate: float,
    max_iteration: int,
    threshold: float,
    criterion: str = "step",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Projected gradient ascent on log L from every sample until `criterion` < `threshold`.

    Each sample stops on its own; returns (samples (k, d), iterations (k,), log L (k,)).
    criterion: "step" = ‖w_{i+1} − w_i‖, "loglik" = |log L_{i+1} − log L_i|,
    "grad" = ‖tangent ∇ log L‖ at the current point (checked before stepping, so 0 steps possible).
    """
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; valid: {', '.join(CRITERIA)}")
    w = project(np.array(start, dtype=float, ndmin=2))
    iterations = np.zeros(w.shape[0], dtype=int)
    value, grad = value_and_gradient(arrays, w)
    active = np.full(w.shape[0], arrays.n_sets > 0)
    if criterion == "grad":
        active &= _tangent_norm(w, grad) >= threshold
    for _ in range(max_iteration):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        new_w = project(w[idx] + learning_rate * grad[idx])  # ascent step, then re-projection
        new_value, new_grad = value_and_gradient(arrays, new_w)
        if criterion == "step":
            change = np.linalg.norm(new_w - w[idx], axis=1)
        elif criterion == "loglik":
            change = np.abs(new_value - value[idx])
        else:
            change = _tangent_norm(new_w, new_grad)
        w[idx], value[idx], grad[idx] = new_w, new_value, new_grad
        iterations[idx] += 1
        active[idx[change < threshold]] = False
    return w, iterations, value
