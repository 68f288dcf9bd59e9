import numpy as np
import pytest
from scipy import stats

from robot_stack.learning.bayes_linear import log_marginal_likelihood, log_predictive, posterior


def dense_posterior(phi, y, lam, s2, m0):
    """Textbook posterior with explicit inverses (reference only)."""
    prec = phi.T @ phi / s2 + np.diag(1.0 / lam)
    cov = np.linalg.inv(prec)
    mean = cov @ (phi.T @ y / s2 + m0 / lam)
    return mean, cov


def test_posterior_matches_dense_solution(rng):
    phi = rng.normal(size=(50, 6))
    y = rng.normal(size=50)
    lam = rng.uniform(0.1, 3.0, size=6)
    m0 = rng.normal(size=6)
    post = posterior(phi, y, lam, 0.3, prior_mean=m0)
    mean, cov = dense_posterior(phi, y, lam, 0.3, m0)
    np.testing.assert_allclose(post.mean, mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(post.cov, cov, rtol=1e-9, atol=1e-12)


def test_predictive_density_matches_scipy(rng):
    phi = rng.normal(size=(30, 4))
    y = rng.normal(size=30)
    post = posterior(phi, y, np.ones(4), 0.2)
    phis = rng.normal(size=(10, 4))
    ys = rng.normal(size=10)
    mean, var = post.predict(phis, include_noise=True)
    ref_var = np.einsum("ij,jk,ik->i", phis, post.cov, phis) + 0.2
    np.testing.assert_allclose(var, ref_var, rtol=1e-12)
    np.testing.assert_allclose(log_predictive(ys, mean, var), stats.norm.logpdf(ys, mean, np.sqrt(var)),
                               rtol=1e-12)


def test_marginal_likelihood_matches_dense_gaussian(rng):
    phi = rng.normal(size=(40, 5))
    y = rng.normal(size=40)
    lam = rng.uniform(0.1, 2.0, size=5)
    m0 = rng.normal(size=5)
    cov = phi @ np.diag(lam) @ phi.T + 0.4 * np.eye(40)
    ref = stats.multivariate_normal(phi @ m0, cov).logpdf(y)
    assert log_marginal_likelihood(phi, y, lam, 0.4, prior_mean=m0) == pytest.approx(ref, rel=1e-10)


def test_stable_for_40_features_and_1e5_samples(rng):
    n, p = 100_000, 40
    z = rng.uniform(0, 1, size=n)
    w = np.linspace(0.1, 20, p // 2)
    phi = np.hstack([np.sin(2 * np.pi * np.outer(z, w)), np.cos(2 * np.pi * np.outer(z, w))])
    k_true = rng.normal(size=p)
    y = phi @ k_true + 0.01 * rng.normal(size=n)
    lam = np.full(p, 1.0)
    lam[:5] = 1e-10  # nearly pruned features must not break the factorisation
    post = posterior(phi, y, lam, 1e-4)
    assert np.all(np.isfinite(post.mean)) and np.all(np.isfinite(post.cov))
    # the same posterior as the textbook formula, nearly-pruned features included
    mean, cov = dense_posterior(phi, y, lam, 1e-4, np.zeros(p))
    np.testing.assert_allclose(post.mean, mean, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(post.cov, cov, rtol=1e-5, atol=1e-14)
    # with every feature free, the data determine K
    full = posterior(phi, y, np.ones(p), 1e-4)
    np.testing.assert_allclose(full.mean, k_true, atol=1e-3)
    assert np.all(np.linalg.eigvalsh(post.cov) > -1e-15)
    assert np.isfinite(log_marginal_likelihood(phi, y, lam, 1e-4))
