"""GP classifier of IMPLIED's P_learned (sec. 4, appendix GP details), in weight space.

Kernel k(z, z') = σ_l² z̃·z̃' + σ_b² on z-scored features z̃ is the covariance of f(z) = x(z)·θ with
x(z) = [σ_l z̃, σ_b] and θ ~ N(0, I): the GP is Bayesian logistic regression on x. The Laplace
approximation in weight space (mode θ̂, covariance (XᵀWX + I)⁻¹) gives, by the Woodbury identity,
the same latent mean k*ᵀ(y − π̂) and variance k** − k*ᵀ(K + W⁻¹)⁻¹k* as GPML Algorithms 3.1/3.2
(scikit-learn's GaussianProcessClassifier), at O(n p²) instead of O(n³) with p = d + 2.

μ and v of Eq. 4 are the mean and variance of σ(f) under the latent posterior N(m, s²): by 32-node
Gauss–Hermite quadrature (default, deterministic) or M seeded Monte-Carlo draws (the paper's way).
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit

__all__ = ["LinearGPClassifier", "sigmoid_moments", "zscore_fit"]

_GH_NODES, _GH_WEIGHTS = np.polynomial.hermite.hermgauss(32)


def zscore_fit(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Training mean and deviation of each column; a zero deviation divides by 1 (spec-notes)."""
    mean = Z.mean(axis=0)
    scale = Z.std(axis=0)
    return mean, np.where(scale > 0, scale, 1.0)


def sigmoid_moments(
    mean: np.ndarray,
    var: np.ndarray,
    mc_samples: int | None = None,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """μ = E[σ(f)] and v = Var[σ(f)] for f ~ N(mean, var) (sec. 4: μ(o), v(o)).

    Quadrature: E[g(f)] = Σ_i w_i g(m + √(2 s²) x_i) / √π. MC: the paper's 1/M sums over M draws.
    """
    mean, var = np.asarray(mean, float), np.maximum(np.asarray(var, float), 0.0)
    if mc_samples is None:
        f = mean[..., None] + np.sqrt(2.0 * var)[..., None] * _GH_NODES
        p = expit(f)
        mu = p @ _GH_WEIGHTS / np.sqrt(np.pi)
        second = (p * p) @ _GH_WEIGHTS / np.sqrt(np.pi)
        return mu, np.clip(second - mu * mu, 0.0, 0.25)
    if rng is None:
        raise ValueError("Monte-Carlo moments need an explicit np.random.Generator")
    draws = rng.standard_normal(mean.shape + (int(mc_samples),))
    p = expit(mean[..., None] + np.sqrt(var)[..., None] * draws)
    return p.mean(axis=-1), p.var(axis=-1)


def _log_posterior(X: np.ndarray, t: np.ndarray, theta: np.ndarray) -> float:
    """Ψ(θ) = Σ log σ(±f) − ½‖θ‖², the Laplace objective (log σ(f) = −log(1 + e^−f))."""
    f = X @ theta
    return float(-np.logaddexp(0.0, -np.where(t > 0, f, -f)).sum() - 0.5 * theta @ theta)


class LinearGPClassifier:
    """Binary GP classifier with a linear-plus-bias kernel, logistic likelihood, Laplace posterior.

    Parameters are stored as given (scikit-learn style); fitted attributes end in ``_``.
    """

    def __init__(
        self,
        signal_variance: float = 1.0,
        bias_variance: float = 0.2,
        mc_samples: int | None = None,
        random_state: np.random.Generator | None = None,
        max_iter: int = 100,
        tol: float = 1e-12,
    ) -> None:
        self.signal_variance = signal_variance
        self.bias_variance = bias_variance
        self.mc_samples = mc_samples
        self.random_state = random_state
        self.max_iter = max_iter
        self.tol = tol

    def _design(self, Z: np.ndarray) -> np.ndarray:
        """x(z) = [σ_l z̃, σ_b]: features whose dot product is the kernel."""
        Zt = (np.asarray(Z, float) - self.mean_) / self.scale_
        bias = np.full((Zt.shape[0], 1), np.sqrt(self.bias_variance))
        return np.hstack([np.sqrt(self.signal_variance) * Zt, bias])

    def fit(self, Z: np.ndarray, y: np.ndarray) -> LinearGPClassifier:
        """Z-score `Z` with its own mean/deviation and find the Laplace posterior of θ."""
        Z = np.asarray(Z, float)
        t = np.asarray(y, dtype=float).ravel()
        if Z.ndim != 2 or Z.shape[0] != t.shape[0] or Z.shape[0] == 0:
            raise ValueError(f"need Z (n, p) and y (n,) with n > 0, got {Z.shape} and {t.shape}")
        if not np.isin(t, (0.0, 1.0)).all():
            raise ValueError("labels must be 0/1 or booleans")
        self.mean_, self.scale_ = zscore_fit(Z)
        X = self._design(Z)
        theta = np.zeros(X.shape[1])
        objective = _log_posterior(X, t, theta)
        self.n_iter_ = 0
        eye = np.eye(X.shape[1])
        for _ in range(self.max_iter):
            self.n_iter_ += 1
            # Newton step on Ψ(θ) = Σ log p(y|f) − ½‖θ‖² (GPML Algorithm 3.1, in weight space)
            pi = expit(X @ theta)
            hessian = (X.T * (pi * (1.0 - pi))) @ X + eye
            delta = np.linalg.solve(hessian, X.T @ (t - pi) - theta)
            if np.max(np.abs(delta)) < self.tol:
                break  # at the mode: a further step would only add rounding noise
            # damp only if Ψ would really drop; rounding-level drops near the mode are accepted
            floor = objective - 1e-12 * (1.0 + abs(objective))
            step, new_objective = 1.0, _log_posterior(X, t, theta + delta)
            while new_objective < floor and step > 1e-8:
                step /= 2.0
                new_objective = _log_posterior(X, t, theta + step * delta)
            theta, objective = theta + step * delta, new_objective
        pi = expit(X @ theta)
        self.theta_ = theta
        self.covariance_ = np.linalg.inv((X.T * (pi * (1.0 - pi))) @ X + np.eye(X.shape[1]))
        self.classes_ = np.array([False, True])
        return self

    def latent_mean_and_variance(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of the Laplace posterior of f at `Z` (GPML Alg. 3.2, lines 4-6)."""
        X = self._design(Z)
        return X @ self.theta_, ((X @ self.covariance_) * X).sum(axis=1)

    def probability_moments(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """μ(o) and v(o): mean and variance of σ(f) at `Z` (v ≤ 1/4, so λ = 1 − 4v ∈ [0, 1])."""
        mean, var = self.latent_mean_and_variance(Z)
        return sigmoid_moments(mean, var, self.mc_samples, self.random_state)

    def predict_proba(self, Z: np.ndarray) -> np.ndarray:
        """Columns [P(rejected), P(accepted)] with P(accepted) = μ = E[σ(f)] (sklearn layout)."""
        mu = self.probability_moments(Z)[0]
        return np.column_stack([1.0 - mu, mu])

    def predict(self, Z: np.ndarray) -> np.ndarray:
        """Accepted iff μ > 0.5."""
        return self.predict_proba(Z)[:, 1] > 0.5
