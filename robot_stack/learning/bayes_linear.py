"""Bayesian linear regression y = phi(z)' K + w, K ~ N(m0, diag(lam)), w ~ N(0, s2).

Numerics follow the whitened form: with Phi_w = Phi diag(sqrt(lam)) the posterior
and the predictive need only the Cholesky factor of A = Phi_w' Phi_w + s2 I
(p x p); no inverse is formed, and lam never appears inverted, so tiny prior
variances (pruned features) stay harmless. Stable for p up to a few hundred and
N into the millions (the data enters only through Phi_w' Phi_w and Phi_w' y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LOG_2PI = math.log(2.0 * math.pi)


def _cho_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve (L L') x = b for lower-triangular L."""
    return np.linalg.solve(L.T, np.linalg.solve(L, b)) if b.ndim else b


def _tri_solve_lower(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    # numpy has no triangular solver; for p <= a few hundred a general solve on a
    # triangular matrix is exact to rounding and cheap compared with forming Phi.
    return np.linalg.solve(L, b)


@dataclass(frozen=True)
class Posterior:
    """Gaussian posterior of K: mean (p,), covariance (p, p), and the noise variance used."""

    mean: np.ndarray
    cov: np.ndarray
    noise_var: float

    def predict(self, phi: np.ndarray, include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean and variance (N,) at feature rows phi (N, p)."""
        mean = phi @ self.mean
        var = np.einsum("ij,jk,ik->i", phi, self.cov, phi)
        var = np.maximum(var, 0.0)
        if include_noise:
            var = var + self.noise_var
        return mean, var


def posterior(phi: np.ndarray, y: np.ndarray, prior_var: np.ndarray, noise_var: float,
              prior_mean: np.ndarray | None = None) -> Posterior:
    """Posterior of K given features phi (N, p) and targets y (N,)."""
    phi = np.asarray(phi, dtype=float)
    y = np.asarray(y, dtype=float).ravel()
    p = phi.shape[1]
    lam = np.asarray(prior_var, dtype=float).ravel()
    m0 = np.zeros(p) if prior_mean is None else np.asarray(prior_mean, dtype=float).ravel()
    s = np.sqrt(lam)
    phi_w = phi * s
    r = y - phi @ m0
    A = phi_w.T @ phi_w + noise_var * np.eye(p)
    L = np.linalg.cholesky(A)
    # mean: m0 + S A^-1 Phi_w' r ; cov: s2 S A^-1 S
    mean = m0 + s * _cho_solve(L, phi_w.T @ r)
    Linv_S = _tri_solve_lower(L, np.diag(s))
    cov = noise_var * (Linv_S.T @ Linv_S)
    return Posterior(mean=mean, cov=0.5 * (cov + cov.T), noise_var=float(noise_var))


def log_predictive(y: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """Gaussian log density of y under N(mean, var), elementwise."""
    return -0.5 * (LOG_2PI + np.log(var) + (y - mean) ** 2 / var)


def log_marginal_likelihood(phi: np.ndarray, y: np.ndarray, prior_var: np.ndarray, noise_var: float,
                            prior_mean: np.ndarray | None = None) -> float:
    """log N(y; Phi m0, Phi diag(lam) Phi' + s2 I), computed in O(N p^2)."""
    phi = np.asarray(phi, dtype=float)
    y = np.asarray(y, dtype=float).ravel()
    n, p = phi.shape
    lam = np.asarray(prior_var, dtype=float).ravel()
    m0 = np.zeros(p) if prior_mean is None else np.asarray(prior_mean, dtype=float).ravel()
    phi_w = phi * np.sqrt(lam)
    r = y - phi @ m0
    A = phi_w.T @ phi_w + noise_var * np.eye(p)
    L = np.linalg.cholesky(A)
    b = _tri_solve_lower(L, phi_w.T @ r)
    quad = (r @ r - b @ b) / noise_var
    logdet = (n - p) * math.log(noise_var) + 2.0 * np.sum(np.log(np.diag(L)))
    return float(-0.5 * (quad + logdet + n * LOG_2PI))
