"""The weight-space Laplace GP equals scikit-learn's GaussianProcessClassifier."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import erf, expit
from sklearn.gaussian_process import GaussianProcessClassifier
from sklearn.gaussian_process import _gpc as sk_gpc
from sklearn.gaussian_process.kernels import ConstantKernel, DotProduct

from app.learning.gp import LinearGPClassifier, sigmoid_moments


def _data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, 4)) * [1.0, 3.0, 0.5, 2.0] + [0.0, 1.0, -2.0, 5.0]
    y = rng.random(n) < expit(Z @ [1.0, -0.5, 0.8, 0.0] - 0.3)
    return Z, y, rng.normal(size=(25, 4)) * 2.0


def _sklearn(signal: float, bias: float) -> GaussianProcessClassifier:
    kernel = ConstantKernel(signal, "fixed") * DotProduct(
        sigma_0=0.0, sigma_0_bounds="fixed"
    ) + ConstantKernel(bias, "fixed")
    return GaussianProcessClassifier(kernel, optimizer=None)


def _williams_barber(mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """scikit-learn's predict_proba average of σ over N(mean, var) (5 erf terms)."""
    alpha = 1 / (2 * var)
    gamma = sk_gpc.LAMBDAS * mean
    integrals = (
        np.sqrt(np.pi / alpha)
        * erf(gamma * np.sqrt(alpha / (alpha + sk_gpc.LAMBDAS**2)))
        / (2 * np.sqrt(var * 2 * np.pi))
    )
    return (sk_gpc.COEFS * integrals).sum(axis=0) + 0.5 * sk_gpc.COEFS.sum()


@pytest.mark.parametrize(("n", "signal", "bias"), [(30, 1.0, 0.2), (120, 2.0, 0.05)])
def test_latent_moments_and_probability_match_sklearn(n: int, signal: float, bias: float) -> None:
    Z, y, query = _data(n, seed=n)
    ours = LinearGPClassifier(signal, bias).fit(Z, y)
    mean, scale = Z.mean(axis=0), Z.std(axis=0)
    theirs = _sklearn(signal, bias).fit((Z - mean) / scale, y)
    sk_mean, sk_var = theirs.latent_mean_and_variance((query - mean) / scale)
    our_mean, our_var = ours.latent_mean_and_variance(query)
    np.testing.assert_allclose(our_mean, sk_mean, rtol=0, atol=1e-8)
    np.testing.assert_allclose(our_var, sk_var, rtol=0, atol=1e-8)
    # sklearn's probability is its erf approximation of E[σ(f)]: the same formula on our moments
    sk_proba = theirs.predict_proba((query - mean) / scale)[:, 1]
    np.testing.assert_allclose(_williams_barber(our_mean, our_var), sk_proba, rtol=0, atol=1e-8)
    # ours is the quadrature value of E[σ(f)], which that approximation only approaches
    np.testing.assert_allclose(ours.predict_proba(query)[:, 1], sk_proba, atol=5e-3)


@pytest.mark.parametrize(
    ("means", "variances", "tol"),
    [
        ([-3.0, -0.4, 0.0, 4.0, 0.7], [0.01, 0.5, 2.0, 1.0, 2.0], 1e-8),
        ([1.2, -2.0], [6.0, 6.0], 1e-5),  # 32 nodes lose accuracy as the latent variance grows
    ],
)
def test_quadrature_moments_match_numerical_integrals(means, variances, tol) -> None:  # noqa: ANN001
    mu, v = sigmoid_moments(np.array(means), np.array(variances))
    for m, s2, got_mu, got_v in zip(means, variances, mu, v, strict=True):
        def density(f: float, m: float = m, s2: float = s2) -> float:
            return np.exp(-((f - m) ** 2) / (2 * s2)) / np.sqrt(2 * np.pi * s2)

        want_mu = quad(lambda f: expit(f) * density(f), -np.inf, np.inf, epsabs=1e-13)[0]
        want_2 = quad(lambda f: expit(f) ** 2 * density(f), -np.inf, np.inf, epsabs=1e-13)[0]
        assert got_mu == pytest.approx(want_mu, abs=tol)
        assert got_v == pytest.approx(want_2 - want_mu**2, abs=tol)
    assert (v <= 0.25).all() and (v >= 0).all()


def test_monte_carlo_option_is_seeded_and_close() -> None:
    Z, y, query = _data(60, seed=1)

    def moments(seed: int) -> tuple[np.ndarray, np.ndarray]:
        gp = LinearGPClassifier(mc_samples=4000, random_state=np.random.default_rng(seed))
        return gp.fit(Z, y).probability_moments(query)

    first, again = moments(7), moments(7)
    np.testing.assert_array_equal(first[0], again[0])
    exact = LinearGPClassifier().fit(Z, y).probability_moments(query)
    np.testing.assert_allclose(first[0], exact[0], atol=0.02)
    np.testing.assert_allclose(first[1], exact[1], atol=0.02)
    with pytest.raises(ValueError, match="Generator"):
        sigmoid_moments(np.zeros(1), np.ones(1), mc_samples=10)


def test_zscoring_uses_training_statistics_and_survives_constant_columns() -> None:
    Z, y, query = _data(40, seed=5)
    Z[:, 2] = 7.0  # zero deviation divides by 1
    gp = LinearGPClassifier().fit(Z, y)
    np.testing.assert_allclose(gp.scale_[2], 1.0)
    np.testing.assert_allclose(gp.mean_, Z.mean(axis=0))
    mean, var = gp.latent_mean_and_variance(query)
    assert np.isfinite(mean).all() and (var > 0).all()
    shifted = LinearGPClassifier().fit(Z + 100.0, y)
    np.testing.assert_allclose(shifted.latent_mean_and_variance(query + 100.0)[0], mean, atol=1e-9)


def test_fit_rejects_bad_labels() -> None:
    with pytest.raises(ValueError, match="0/1"):
        LinearGPClassifier().fit(np.zeros((2, 1)), np.array([0, 2]))


def test_separable_far_apart_data_converges() -> None:
    Z = np.concatenate([np.full((20, 1), -50.0), np.full((20, 1), 50.0)])
    y = np.r_[np.zeros(20), np.ones(20)]
    gp = LinearGPClassifier(signal_variance=4.0).fit(Z, y)
    mu, v = gp.probability_moments(np.array([[-50.0], [50.0]]))
    assert gp.n_iter_ < gp.max_iter
    assert mu[0] < 0.1 < 0.9 < mu[1] and (v < 0.05).all()
