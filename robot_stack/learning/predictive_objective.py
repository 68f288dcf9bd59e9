"""The multi-task predictive objective (paper Eq. 3) as a CasADi expression.

For one error component and tasks m = 1..M with splits s (training indices T,
validation indices V, weight w_s):

    J(theta, lambda, sigma_w) = (1/M) sum_m sum_s w_s (1/|V|) sum_{i in V} -log q^m(y_i | z_i, D_T)

where q^m is the Bayesian-linear-regression posterior predictive of task m from
its training samples T: features phi(z; theta), prior K ~ N(0, diag(lambda)),
task noise variance sigma_w^m. Computed in the whitened form (Phi_w = Phi
diag(sqrt(lambda)), A = Phi_w' Phi_w + sigma I), so that only A is factorised.

The decision vector is x = [theta; log lambda; log sigma_w^1..M], positive
hyperparameters in log space. The same expression serves Ipopt (trigonometric
and constant features) and Adam (network features).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from robot_stack.learning.feature_map import FeatureMap
from robot_stack.learning.splits import Split

HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass
class HyperLayout:
    """Where theta, log lambda and log sigma_w sit in the decision vector x.

    `lam_map` (n_features, n_lam) maps the free prior variances to the features'
    (identity: one lambda per feature; a 0/1 matrix ties features together).
    """

    n_theta: int
    n_lam: int
    n_tasks: int
    lam_map: np.ndarray

    @property
    def size(self) -> int:
        return self.n_theta + self.n_lam + self.n_tasks

    @property
    def n_features(self) -> int:
        return self.lam_map.shape[0]

    def feature_lam(self, log_lam):
        """Prior variance of each feature from the free log-variances (numpy or CasADi)."""
        if isinstance(log_lam, np.ndarray):
            return self.lam_map @ np.exp(log_lam)
        return ca.mtimes(ca.DM(self.lam_map), ca.exp(log_lam))

    def pack(self, theta: np.ndarray, log_lam: np.ndarray, log_s2: np.ndarray) -> np.ndarray:
        return np.concatenate([np.ravel(theta), np.ravel(log_lam), np.ravel(log_s2)]).astype(float)

    def unpack(self, x):
        a, b = self.n_theta, self.n_theta + self.n_lam
        return x[:a], x[a:b], x[b:]


def make_layout(feature_map: FeatureMap, n_tasks: int, lam_map: np.ndarray | None = None) -> HyperLayout:
    """The decision-vector layout for a feature map (one lambda per feature unless lam_map ties them)."""
    p = feature_map.n_features
    lam_map = np.eye(p) if lam_map is None else np.asarray(lam_map, dtype=float)
    if lam_map.ndim != 2 or lam_map.shape[0] != p:
        raise ValueError(f"lam_map must have {p} rows (one per feature), got shape {lam_map.shape}")
    return HyperLayout(feature_map.n_params, lam_map.shape[1], n_tasks, lam_map)


def split_nll(phi: ca.MX, y: np.ndarray, split: Split, lam: ca.MX, s2: ca.MX) -> ca.MX:
    """Mean negative log posterior predictive on split.val, the posterior from split.train."""
    p = phi.shape[1]
    sqrt_lam_row = ca.reshape(ca.sqrt(lam), 1, p)
    phi_t = phi[split.train.tolist(), :]
    phi_v = phi[split.val.tolist(), :]
    w_t = phi_t * ca.repmat(sqrt_lam_row, phi_t.shape[0], 1)
    w_v = phi_v * ca.repmat(sqrt_lam_row, phi_v.shape[0], 1)
    A = ca.mtimes(w_t.T, w_t) + s2 * ca.MX.eye(p)
    X = ca.solve(A, ca.horzcat(ca.mtimes(w_t.T, ca.DM(y[split.train])), w_v.T))
    mean = ca.mtimes(w_v, X[:, 0])
    var = s2 * (1.0 + ca.sum1(w_v.T * X[:, 1:]).T)
    r = ca.DM(y[split.val]) - mean
    return ca.sum1(HALF_LOG_2PI + 0.5 * ca.log(var) + 0.5 * r * r / var) / split.val.size


def multitask_objective(feature_map: FeatureMap, z_list: Sequence[np.ndarray], y_list: Sequence[np.ndarray],
                        splits: Sequence[Sequence[Split]],
                        lam_map: np.ndarray | None = None) -> tuple[ca.MX, ca.MX, HyperLayout]:
    """(objective expression, decision symbol x, layout) for one component over all tasks."""
    layout = make_layout(feature_map, len(z_list), lam_map)
    x = ca.MX.sym("x", layout.size)
    theta, log_lam, log_s2 = layout.unpack(x)
    lam = layout.feature_lam(log_lam)
    total = 0
    for m, (z, y) in enumerate(zip(z_list, y_list)):
        phi = feature_map.casadi(ca.DM(z), theta if layout.n_theta else None)
        s2 = ca.exp(log_s2[m])
        for split in splits[m]:
            total = total + split.weight * split_nll(phi, y, split, lam, s2)
    return total / len(z_list), x, layout


def marginal_likelihood_objective(feature_map: FeatureMap, z: np.ndarray, y: np.ndarray,
                                  lam_map: np.ndarray | None = None) -> tuple[ca.MX, ca.MX, HyperLayout]:
    """-(1/N) log p(y | theta, lambda, sigma) of one task (sparse-spectrum GP evidence).

    log p = -1/2 [ (y'y - b' A^-1 b)/sigma + (N - p) log sigma + log det A + N log 2 pi ],
    with b = Phi_w' y and A = Phi_w' Phi_w + sigma I (the (N/2 - p/2) log sigma term is
    what keeps the noise from collapsing, docs/platform-notes.md, "Learning").
    """
    layout = make_layout(feature_map, 1, lam_map)
    x = ca.MX.sym("x", layout.size)
    theta, log_lam, log_s2 = layout.unpack(x)
    lam = layout.feature_lam(log_lam)
    n, p = z.shape[0], feature_map.n_features
    phi = feature_map.casadi(ca.DM(z), theta if layout.n_theta else None)
    w = phi * ca.repmat(ca.reshape(ca.sqrt(lam), 1, p), n, 1)
    s2 = ca.exp(log_s2[0])
    A = ca.mtimes(w.T, w) + s2 * ca.MX.eye(p)
    b = ca.mtimes(w.T, ca.DM(y))
    quad = (float(y @ y) - ca.dot(b, ca.solve(A, b))) / s2
    logdet = (n - p) * log_s2[0] + ca.log(ca.det(A))
    return 0.5 * (quad + logdet) / n + HALF_LOG_2PI, x, layout
