"""PIE's projected gradient ascent on log L (Eq. 1), compiled: one sample at a time, no temporaries.

`pie.refine` runs this loop up to `max_iteration` times per update and per sample, on products
of (N·A, d) by d with d ~ 10: numpy's per-call cost is most of the time there, so the loop is
compiled with numba (how much it saves: docs/learning_core.md, "Performance"). Each sample's
path is independent of the others', as in `pie._ascend` (the numpy reference the tests compare
with): the same iterations and w within 1e-12. f⁺'s log-sum-exp is shifted by its own maximum,
so no f⁺ sum underflows.

Compiled on first use and cached next to this file (`cache=True`); `nogil` lets the server's
update threads run it in parallel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CRITERION_CODES = {"step": 0, "loglik": 1, "grad": 2}


@njit(cache=True, nogil=True)
def _value_and_gradient(scaled_phi: np.ndarray, scaled_goal: np.ndarray, accepted: np.ndarray,
                        valid: np.ndarray, w: np.ndarray, grad: np.ndarray,
                        u: np.ndarray) -> float:
    """log L(w) of Eq. 1 for one sample `w` (d,); its gradient is written into `grad`.

    `u` (2, A) is scratch: the exponents, then the weights exp(u − max) over f⁺ ∪ f⁻.
    """
    n, width = scaled_goal.shape
    d = scaled_phi.shape[1]
    grad[:] = 0.0
    value = 0.0
    for r in range(n):
        top, top_acc = -np.inf, -np.inf
        for a in range(width):
            if valid[r, a]:
                # u[a] = β_m (R_goal + γ w·φ), Eq. 1's exponent
                x = scaled_goal[r, a]
                row = r * width + a
                for q in range(d):
                    x += scaled_phi[row, q] * w[q]
                u[0, a] = x
                top = max(top, x)
                if accepted[r, a]:
                    top_acc = max(top_acc, x)
        total, total_acc = 0.0, 0.0
        same_top = top_acc == top  # f⁺ holds the maximum: one exponential serves both sums
        for a in range(width):
            if valid[r, a]:
                e = math.exp(u[0, a] - top)
                total += e
                if accepted[r, a]:
                    e_acc = e if same_top else math.exp(u[0, a] - top_acc)
                    total_acc += e_acc
                    u[1, a] = e_acc
                u[0, a] = e
        # log P(f⁺|w) = lse over f⁺ − lse over f⁺ ∪ f⁻
        value += (math.log(total_acc) + top_acc) - (math.log(total) + top)
        for a in range(width):
            if valid[r, a]:
                # ∂/∂w = β_m γ (E_{f⁺}[φ] − E_{f⁺∪f⁻}[φ]) under the Boltzmann weights
                c = -u[0, a] / total
                if accepted[r, a]:
                    c += u[1, a] / total_acc
                row = r * width + a
                for q in range(d):
                    grad[q] += c * scaled_phi[row, q]
    return value


@njit(cache=True, nogil=True)
def _unit(w: np.ndarray) -> None:
    """Scale `w` onto the unit sphere in place (a zero vector stays zero)."""
    norm = 0.0
    for q in range(w.shape[0]):
        norm += w[q] * w[q]
    norm = math.sqrt(norm)
    if norm > 0.0:
        for q in range(w.shape[0]):
            w[q] /= norm


@njit(cache=True, nogil=True)
def _tangent_norm(w: np.ndarray, grad: np.ndarray) -> float:
    """‖∇ − (w·∇) w‖: the gradient's part along the sphere."""
    radial = 0.0
    for q in range(w.shape[0]):
        radial += w[q] * grad[q]
    norm = 0.0
    for q in range(w.shape[0]):
        norm += (grad[q] - radial * w[q]) ** 2
    return math.sqrt(norm)


@njit(cache=True, nogil=True)
def ascend(scaled_phi: np.ndarray, scaled_goal: np.ndarray, accepted: np.ndarray,
           valid: np.ndarray, start: np.ndarray, learning_rate: float, max_iteration: int,
           threshold: float, criterion: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every row of `start` (k, d) refined on its own; returns (samples, iterations, log L).

    criterion (CRITERION_CODES): 0 ‖w_{i+1} − w_i‖, 1 |log L_{i+1} − log L_i|, 2 tangent ‖∇‖
    at the current point (checked before stepping, so 0 steps possible).
    """
    k, d = start.shape
    samples = np.empty((k, d))
    iterations = np.zeros(k, dtype=np.int64)
    values = np.zeros(k)
    grad, new_grad = np.empty(d), np.empty(d)
    u = np.empty((2, scaled_goal.shape[1]))
    new_w = np.empty(d)
    for j in range(k):
        w = start[j].copy()
        _unit(w)
        if scaled_goal.shape[0] == 0:  # no feedback set: nothing to climb
            samples[j] = w
            continue
        value = _value_and_gradient(scaled_phi, scaled_goal, accepted, valid, w, grad, u)
        moving = criterion != 2 or _tangent_norm(w, grad) >= threshold
        steps = 0
        while moving and steps < max_iteration:
            for q in range(d):
                new_w[q] = w[q] + learning_rate * grad[q]  # ascent step, then re-projection
            _unit(new_w)
            new_value = _value_and_gradient(scaled_phi, scaled_goal, accepted, valid, new_w,
                                            new_grad, u)
            if criterion == 0:
                change = 0.0
                for q in range(d):
                    change += (new_w[q] - w[q]) ** 2
                change = math.sqrt(change)
            elif criterion == 1:
                change = abs(new_value - value)
            else:
                change = _tangent_norm(new_w, new_grad)
            w[:], grad[:], value = new_w, new_grad, new_value
            steps += 1
            moving = not change < threshold  # as the reference: a NaN change keeps going
        samples[j], iterations[j], values[j] = w, steps, value
    return samples, iterations, values


def warm() -> None:
    """Compile (or load from the cache) before the first real update needs it."""
    ascend(np.zeros((2, 1)), np.zeros((1, 2)), np.array([[True, False]]),
           np.ones((1, 2), dtype=bool), np.ones((1, 1)), 0.1, 1, 1e-3, 0)
