"""PIE (sec. 2, Eq. 1): Boltzmann likelihood of the accepted sets and the belief refinement loop.

A feedback set is one `Options` with a label for every feasible action (direct for the chosen one,
derived for the rest). Eq. 1, per set: P(f⁺|w) = Σ_{a∈f⁺} B_m(s,a) / Σ_{a∈f⁺∪f⁻} B_m(s,a) with
B_m(s,a) = exp(β_m (R_goal_c(s,a) + γ w·φ_c(s,a))). Every set of the history is packed once into
padded (N, A) arrays so the log-likelihood and gradient of all k samples are two matrix products.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.learning import ascent
from app.learning.evidence import Options

__all__ = [
    "CRITERIA",
    "FeedbackArrays",
    "pack",
    "log_likelihood",
    "value_and_gradient",
    "refine",
    "refine_reference",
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

    @functools.cached_property
    def scaled_phi(self) -> np.ndarray:
        """β_m γ φ flattened to (N·A, d): the linear map from w to the exponents of Eq. 1."""
        n, width, d = self.phi.shape
        return (self.beta[:, None, None] * self.gamma * self.phi).reshape(n * width, d)

    @functools.cached_property
    def scaled_goal(self) -> np.ndarray:
        """β_m R_goal, (N, A)."""
        return self.beta[:, None] * self.r_goal

    @functools.cached_property
    def masked_goal(self) -> np.ndarray:
        """β_m R_goal with −inf on padding, (N, A): exp of the exponent is 0 there."""
        return np.where(self.valid, self.scaled_goal, -np.inf)

    @functools.cached_property
    def accepted_weight(self) -> np.ndarray:
        """f⁺ membership as 1.0 / 0.0, (N, A)."""
        return self.accepted.astype(float)

    @property
    def n_sets(self) -> int:
        """N, the number of informative feedback sets."""
        return int(self.r_goal.shape[0])

    @property
    def dim(self) -> int:
        """d, the preference feature dimension."""
        return int(self.phi.shape[2])


def _accepted_flags(o: Options, labels: dict[str, bool]) -> list[bool]:
    """f⁺ membership of each feasible action: direct label if chosen, else the derived one."""
    chosen, direct = o.chosen, bool(o.direct)
    try:
        return [direct if i == chosen else bool(labels[key]) for i, key in enumerate(o.keys)]
    except KeyError as exc:
        raise ValueError(f"no derived label for {exc.args[0]!r} at t={o.t} ({o.collaborator})"
                         ) from None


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
    The kept sets are copied in one scatter per array (the replays pack every prefix).
    """
    if len(history) != len(labels):
        raise ValueError(f"{len(history)} feedback sets but {len(labels)} label dicts")
    kept: list[Options] = []
    flags: list[bool] = []
    for o, lab in zip(history, labels, strict=True):
        if o.direct is None:
            continue
        mask = _accepted_flags(o, lab)
        if any(mask) and not all(mask):
            kept.append(o)
            flags += mask
    if dim is None:
        dim = history[0].phi.shape[1] if history else 0
    sizes = np.array([len(o.keys) for o in kept], dtype=int)
    n, width = len(kept), int(sizes.max(initial=0))
    r_goal = np.zeros((n, width))
    phi = np.zeros((n, width, dim))
    accepted = np.zeros((n, width), dtype=bool)
    valid = np.zeros((n, width), dtype=bool)
    if n:
        rows = np.repeat(np.arange(n), sizes)
        cols = np.arange(rows.size) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        r_goal[rows, cols] = np.concatenate([o.r_goal for o in kept])
        phi[rows, cols] = np.concatenate([o.phi for o in kept])
        accepted[rows, cols] = flags
        valid[rows, cols] = True
    beta = np.array([beta_exp if o.modality == "explicit" else beta_imp for o in kept],
                    dtype=float)
    return FeedbackArrays(r_goal, phi, accepted, valid, beta, float(gamma))


_CHUNK = 256  # feedback sets per block: keeps the (block, A, k) temporaries in cache


def _log_partitions(
    u: np.ndarray, valid: np.ndarray, accepted: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Softmax weights over f⁺ and over f⁺ ∪ f⁻ and both log-normalisers; u is (N, A, k).

    One exponential serves both sums (f⁺ ⊂ f⁺ ∪ f⁻); rows whose f⁺ sum underflows are redone
    with their own shift. The general path, taken by a block where some f⁺ sum underflows.
    """
    valid, accepted = valid[:, :, None], accepted[:, :, None]
    top = np.where(valid, u, -np.inf).max(axis=1, keepdims=True)
    e = np.exp(np.minimum(u - top, 0.0)) * valid
    e_acc = e * accepted
    total, total_acc = e.sum(axis=1, keepdims=True), e_acc.sum(axis=1, keepdims=True)
    shift = top
    rows = np.flatnonzero((total_acc[:, 0, :] < 1e-250).any(axis=1))
    if rows.size:
        shift = top.copy()
        shift[rows] = np.where(accepted[rows], u[rows], -np.inf).max(axis=1, keepdims=True)
        e_acc[rows] = np.exp(np.minimum(u[rows] - shift[rows], 0.0)) * accepted[rows]
        total_acc[rows] = e_acc[rows].sum(axis=1, keepdims=True)
    lse_all = (np.log(total) + top)[:, 0, :]
    lse_acc = (np.log(total_acc) + shift)[:, 0, :]
    return e_acc / total_acc, lse_acc, e / total, lse_all


def _block(
    arrays: FeedbackArrays, lo: int, hi: int, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """log L and its gradient over the sets lo:hi, for each row of `w` (k, d).

    The same numbers as `_log_partitions` (padding is −inf in `masked_goal`, so exp gives the
    zeros its `valid` mask does), with the temporaries reused in place: refine calls this up to
    `max_iteration` times per update, so its cost is the learner's.
    """
    n, width, k = hi - lo, arrays.phi.shape[1], w.shape[0]
    scaled_phi = arrays.scaled_phi[lo * width : hi * width]
    # u[n, a, j] = β_m (R_goal + γ w_j·φ), Eq. 1's exponent
    u = (scaled_phi @ w.T).reshape(n, width, k)
    u += arrays.masked_goal[lo:hi, :, None]
    top = u.max(axis=1, keepdims=True)
    u -= top
    e = np.exp(u, out=u)
    total = e.sum(axis=1, keepdims=True)
    e_acc = e * arrays.accepted_weight[lo:hi, :, None]
    total_acc = e_acc.sum(axis=1, keepdims=True)
    if total_acc.min() < 1e-250:  # f⁺ far below the row's maximum: shift f⁺ on its own
        u = arrays.scaled_goal[lo:hi, :, None] + (scaled_phi @ w.T).reshape(n, width, k)
        p_acc, lse_acc, p_all, lse_all = _log_partitions(
            u, arrays.valid[lo:hi], arrays.accepted[lo:hi]
        )
        diff = p_acc - p_all
    else:
        top = top[:, 0, :]
        lse_acc, lse_all = np.log(total_acc[:, 0, :]) + top, np.log(total[:, 0, :]) + top
        e_acc /= total_acc
        e /= total
        diff = np.subtract(e_acc, e, out=e_acc)
    # ∂/∂w log P(f⁺|w) = β_m γ (E_{f⁺}[φ] − E_{f⁺∪f⁻}[φ]) under the Boltzmann weights
    return (lse_acc - lse_all).sum(axis=0), (scaled_phi.T @ diff.reshape(-1, k)).T


def value_and_gradient(arrays: FeedbackArrays, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log L(w) of Eq. 1 and its gradient for each row of `w` (k, d): shapes (k,), (k, d)."""
    w = np.atleast_2d(np.asarray(w, float))
    if arrays.n_sets <= _CHUNK and arrays.n_sets:  # one block: its sums are the totals
        return _block(arrays, 0, arrays.n_sets, w)
    value, grad = np.zeros(w.shape[0]), np.zeros_like(w)
    for lo in range(0, arrays.n_sets, _CHUNK):
        block_value, block_grad = _block(arrays, lo, min(lo + _CHUNK, arrays.n_sets), w)
        value += block_value
        grad += block_grad
    return value, grad


def log_likelihood(arrays: FeedbackArrays, w: np.ndarray) -> np.ndarray:
    """log L(w) of Eq. 1 for each row of `w`."""
    return value_and_gradient(arrays, w)[0]


def _row_norm(x: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """‖x‖ of each row of a real (k, d) array: `np.linalg.norm(x, axis=-1)`'s numbers without
    its per-call dispatch (the refine loop calls it twice per iteration)."""
    return np.sqrt(np.add.reduce(x * x, axis=-1, keepdims=keepdims))


def project(w: np.ndarray) -> np.ndarray:
    """Rows of `w` scaled onto the unit sphere (a zero row stays zero)."""
    norm = _row_norm(w, keepdims=True)
    return np.divide(w, norm, out=np.zeros_like(w, dtype=float), where=norm > 0)


def _tangent_norm(w: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """‖∇‖ on the sphere: the radial part of the gradient cannot vanish under ‖w‖ = 1."""
    radial = np.sum(w * grad, axis=1, keepdims=True) * w
    return np.linalg.norm(grad - radial, axis=1)


def _check_criterion(criterion: str) -> None:
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; valid: {', '.join(CRITERIA)}")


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
    The loop is compiled (`app.learning.ascent`); `refine_reference` is the same in numpy.
    """
    _check_criterion(criterion)
    # imported here: numba costs ~110 MB per process, and a process that never refines (the web
    # server's request workers, an evaluation's parent) need not carry it

    w, iterations, value = ascent.ascend(
        arrays.scaled_phi, arrays.scaled_goal, arrays.accepted, arrays.valid,
        np.array(start, dtype=float, ndmin=2), float(learning_rate), int(max_iteration),
        float(threshold), ascent.CRITERION_CODES[criterion])
    return w, iterations.astype(int), value


def refine_reference(
    arrays: FeedbackArrays,
    start: np.ndarray,
    learning_rate: float,
    max_iteration: int,
    threshold: float,
    criterion: str = "step",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`refine` in vectorised numpy (Eq. 1 through `value_and_gradient`): the reference the
    compiled loop is tested against."""
    _check_criterion(criterion)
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
            change = _row_norm(new_w - w[idx])
        elif criterion == "loglik":
            change = np.abs(new_value - value[idx])
        else:
            change = _tangent_norm(new_w, new_grad)
        w[idx], value[idx], grad[idx] = new_w, new_value, new_grad
        iterations[idx] += 1
        active[idx[change < threshold]] = False
    return w, iterations, value
