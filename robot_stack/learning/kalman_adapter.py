"""Online adaptation of the error-model coefficients K (paper Sec. II-B, Eq. 4).

Per error component j, K^j follows a random walk K_{k+1} = K_k + v_k,
v_k ~ N(0, sigma_q I), and each measurement is y_k = phi(z_k)' K_k + w_k,
w_k ~ N(0, sigma_r). A Kalman filter starts from the trained prior
N(prior_mean, diag(prior_var)). `sigma_q` and `sigma_r` are VARIANCES (the
paper's notation), in the squared units of y; each may be one number for all
components or one per component.

With `sigma_r=None` the measurement-noise variance of the new task is estimated
first: the first `init_batch` samples are buffered, sigma_r maximises their
marginal likelihood under the prior (bounded to `sigma_r_bounds` times the
model's default noise variance: the estimate can absorb model mismatch,
docs/platform-notes.md, "Learning"), and then the buffered samples are filtered in order.

`innovation_gate` (in standard deviations; inf = off, the paper's filter): a sample whose
innovation y - phi'K exceeds that many predicted standard deviations, sqrt(phi'P phi +
sigma_r), leaves the component's K unchanged (the random-walk step still widens P) and is
counted in `gated`. It keeps K from chasing errors the features cannot represent (a push
that is a function of time, not of z) once K has settled.

`inflation_level` (adaptive process noise; None = off, the paper's filter, bit for bit): a
chi-square level in (0, 1). Per component and sample, after the random-walk step, the
squared normalised innovation nu^2 / S (nu = y - phi'K in units of y, S = phi'P phi +
sigma_r in squared units of y) is compared with gamma = chi2_1^-1(inflation_level), the
level's quantile of a chi-square with one degree of freedom (dimensionless; 0.9999 gives
15.1). If nu^2 > gamma S the sample is inconsistent with the filter's own predictive (a task
switch, a jump of the true K), and P is inflated isotropically, like a larger random-walk
step:

    P <- P + q I,   q = (nu^2 / gamma - S) / (phi' phi)   [units of K^2]

the smallest isotropic inflation after which the sample is consistent at the level
(phi'P phi + sigma_r = nu^2 / gamma). The update then uses the inflated P, so K moves
further towards the new task; P shrinks again through the following updates. Consistent
samples (nu^2 <= gamma S) leave P exactly as without the option. Samples that inflate are
counted in `inflated`, and the largest q in `max_inflation`. With an innovation gate as well,
the gate is tested on the inflated S (so with gate^2 >= gamma an inflated sample is never
gated).
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Sequence

import numpy as np

from robot_stack.learning.bayes_linear import log_marginal_likelihood
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.trig_features import TrigFeatures

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
SYMMETRISE_EVERY = 256  # updates between re-symmetrisations of P (rounding drift)


def _per_component(value, n: int, name: str, allow_none: bool = False) -> list:
    if value is None and allow_none:
        return [None] * n
    vals = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value] * n
    if len(vals) != n:
        raise ValueError(f"{name} must be one number or {n} numbers (one per component), got {len(vals)}")
    out = []
    for v in vals:
        if v is None and allow_none:
            out.append(None)
            continue
        v = float(v)
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
        out.append(v)
    return out


class KalmanAdapter:
    """Kalman filter on the coefficients K of every component of an ErrorModel."""

    def __init__(self, model: ErrorModel, sigma_q: float | Sequence[float],
                 sigma_r: float | Sequence[float] | None = None, init_batch: int = 50,
                 sigma_r_bounds: tuple[float, float] = (1e-3, 1e3), on_invalid: str = "raise",
                 innovation_gate: float = math.inf, inflation_level: float | None = None) -> None:
        if not isinstance(model, ErrorModel):
            raise ValueError(f"model must be an ErrorModel, got {type(model).__name__}")
        if on_invalid not in ("raise", "skip"):
            raise ValueError(f"on_invalid must be 'raise' or 'skip', got {on_invalid!r}")
        if int(init_batch) < 2:
            raise ValueError(f"init_batch must be >= 2, got {init_batch}")
        lo, hi = sigma_r_bounds
        if not 0 < lo < hi:
            raise ValueError(f"sigma_r_bounds must satisfy 0 < low < high, got {sigma_r_bounds}")
        n = model.n_outputs
        self.model = model
        self.sigma_q = _per_component(sigma_q, n, "sigma_q")
        self.sigma_r = _per_component(sigma_r, n, "sigma_r", allow_none=True)
        if any(r is not None and r <= 0 for r in self.sigma_r):
            raise ValueError("sigma_r must be > 0")
        self.init_batch = int(init_batch)
        self.sigma_r_bounds = (float(lo), float(hi))
        self.on_invalid = on_invalid
        gate = float(innovation_gate)
        if not gate > 0:
            raise ValueError(f"innovation_gate must be > 0 standard deviations (inf: off), got {innovation_gate}")
        self.innovation_gate2 = gate * gate
        self.inflation_level = None if inflation_level is None else float(inflation_level)
        self.inflation_threshold = inflation_threshold(self.inflation_level)
        self.inflated = 0
        self.max_inflation = 0.0
        self.gated = 0
        self.rejected = 0
        self.n_updates = 0
        self._fast = [isinstance(c.features, TrigFeatures) and not c.features.bias for c in model.components]
        self._omega2pi = [2.0 * math.pi * c.features.omega if f else None
                          for c, f in zip(model.components, self._fast)]
        # sigma_q I per component, preallocated (the random-walk step is one in-place add)
        self._q_eye = [q * np.eye(c.n_features) for q, c in zip(self.sigma_q, model.components)]
        self._single = model.n_outputs == 1 and model.input_dim >= 1
        self.reset()

    # -- state --------------------------------------------------------------
    def reset(self) -> None:
        """Back to the trained prior (and to an empty sigma_r batch where it is estimated)."""
        self.mean = [c.prior_mean.copy() for c in self.model.components]
        self.cov = [np.diag(c.prior_var).astype(float) for c in self.model.components]
        self._estimating = [r is None for r in self.sigma_r]
        self._sigma_r_given = list(self.sigma_r)
        self._buffer_z: list[np.ndarray] = []
        self._buffer_y: list[np.ndarray] = []
        self._since_sym = 0

    @property
    def ready(self) -> bool:
        """True once sigma_r is known for every component (always, when it was given)."""
        return not any(self._estimating)

    def stacked_mean(self) -> np.ndarray:
        """[K^1; ...; K^n_e]: the coefficient vector the MPC takes as a parameter."""
        return np.concatenate(self.mean)

    # -- update -------------------------------------------------------------
    def _validated(self, z, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d, n_e = self.model.input_dim, self.model.n_outputs
        z = np.asarray(z, dtype=float)
        y = np.asarray(y, dtype=float)
        if z.ndim == 1:
            z = z.reshape(1, -1) if z.size == d else z.reshape(-1, 1) if d == 1 else z
        if y.ndim == 0:
            y = y.reshape(1, 1)
        elif y.ndim == 1:
            y = y.reshape(-1, 1) if n_e == 1 else y.reshape(1, -1) if y.size == n_e else y
        if z.ndim != 2 or z.shape[1] != d:
            raise ValueError(f"z must have shape (N, {d}) or ({d},), got {np.shape(z)}")
        if y.ndim != 2 or y.shape[1] != n_e or y.shape[0] != z.shape[0]:
            raise ValueError(f"y must have shape ({z.shape[0]}, {n_e}) to match z, got {np.shape(y)}")
        ok = np.isfinite(z).all(axis=1) & np.isfinite(y).all(axis=1)
        return z, y, ok

    def update(self, z, y) -> int:
        """Filter one sample (z (d,), y scalar or (n_e,)) or a batch (z (N, d), y (N,) / (N, n_e)).

        A sample with NaN/inf is rejected: with on_invalid="raise" (default) a
        ValueError and no change at all to the filter; with "skip" the bad
        samples are dropped and counted in `rejected`. Returns samples accepted.
        """
        if (self._single and not self._estimating[0] and isinstance(y, float) and isinstance(z, np.ndarray)
                and z.shape == (self.model.input_dim,) and math.isfinite(y) and np.isfinite(z).all()):
            # fast path: one sample of a one-component model (the control loop's call)
            self._update_one(z, (y,))
            return 1
        z, y, ok = self._validated(z, y)
        if not ok.all():
            if self.on_invalid == "raise":
                raise ValueError(f"update: {int((~ok).sum())} sample(s) of z or y are NaN or inf; "
                                 "the filter state is unchanged")
            self.rejected += int((~ok).sum())
            z, y = z[ok], y[ok]
        for i in range(z.shape[0]):
            self._update_one(z[i], y[i])
        return int(z.shape[0])

    def _phi(self, j: int, z_row: np.ndarray) -> np.ndarray:
        if self._fast[j]:
            ph = self._omega2pi[j] @ z_row
            return np.concatenate((np.sin(ph), np.cos(ph)))
        return self.model.components[j].features.numpy(z_row.reshape(1, -1))[0]

    def _update_one(self, z_row: np.ndarray, y_row: np.ndarray) -> None:
        if not self.ready:
            self._buffer_z.append(z_row.copy())
            self._buffer_y.append(y_row.copy())
            if len(self._buffer_z) >= self.init_batch:
                self._estimate_sigma_r()
            return
        for j in range(len(self.mean)):
            phi = self._phi(j, z_row)
            P = self.cov[j]
            if self.sigma_q[j]:
                P += self._q_eye[j]
            Pphi = P @ phi
            s_var = phi @ Pphi + self.sigma_r[j]
            innovation = y_row[j] - phi @ self.mean[j]
            if self.inflation_threshold is not None and innovation * innovation > self.inflation_threshold * s_var:
                Pphi, s_var = self._inflate(j, phi, innovation, s_var)
            if innovation * innovation > self.innovation_gate2 * s_var:
                self.gated += 1
                continue
            gain = Pphi / s_var
            self.mean[j] += gain * innovation
            P -= np.multiply.outer(gain, Pphi)
        self.n_updates += 1
        self._since_sym += 1
        if self._since_sym >= SYMMETRISE_EVERY:
            for P in self.cov:
                P += P.T
                P *= 0.5
            self._since_sym = 0

    def _inflate(self, j: int, phi: np.ndarray, innovation: float, s_var: float) -> tuple[np.ndarray, float]:
        """P^j += q I with q making innovation^2 / S equal the threshold; returns (P phi, S) after it."""
        phi2 = float(phi @ phi)
        if phi2 <= 0.0:
            return self.cov[j] @ phi, s_var  # phi = 0: no inflation of P changes S
        q = (innovation * innovation / self.inflation_threshold - s_var) / phi2
        P = self.cov[j]
        P.flat[:: P.shape[0] + 1] += q
        self.inflated += 1
        self.max_inflation = max(self.max_inflation, q)
        Pphi = P @ phi
        return Pphi, phi @ Pphi + self.sigma_r[j]

    def _estimate_sigma_r(self) -> None:
        z = np.vstack(self._buffer_z)
        y = np.vstack(self._buffer_y)
        for j, comp in enumerate(self.model.components):
            if not self._estimating[j]:
                continue
            phi = comp.features.numpy(z)
            base = comp.default_noise_var
            lo, hi = (math.log(base * b) for b in self.sigma_r_bounds)

            def nlml(log_r: float) -> float:
                return -log_marginal_likelihood(phi, y[:, j], np.diag(self.cov[j]), math.exp(log_r),
                                                prior_mean=self.mean[j])

            self.sigma_r[j] = math.exp(_golden_min(nlml, lo, hi))
            self._estimating[j] = False
        zs, ys = self._buffer_z, self._buffer_y
        self._buffer_z, self._buffer_y = [], []
        for zr, yr in zip(zs, ys):
            self._update_one(zr, yr)

    # -- prediction -----------------------------------------------------------
    def predict(self, z, include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of e(z) under the current K: shapes (N,) for one component, (N, n_e) for several."""
        z = self.model._check_z(z)
        means, vars_ = [], []
        for j, comp in enumerate(self.model.components):
            phi = comp.features.numpy(z)
            means.append(phi @ self.mean[j])
            v = np.maximum(np.einsum("ij,jk,ik->i", phi, self.cov[j], phi), 0.0)
            if include_noise:
                r = self.sigma_r[j] if self.sigma_r[j] is not None else comp.default_noise_var
                v = v + r
            vars_.append(v)
        if len(means) == 1:
            return means[0], vars_[0]
        return np.column_stack(means), np.column_stack(vars_)


def inflation_threshold(level: float | None) -> float | None:
    """gamma = chi2_1^-1(level), the level's quantile of a chi-square with one degree of freedom
    (dimensionless): (Phi^-1((1 + level) / 2))^2; None for None (inflation off)."""
    if level is None:
        return None
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"inflation_level must be a chi-square level in (0, 1) (None: off), got {level}")
    return NormalDist().inv_cdf(0.5 * (1.0 + level)) ** 2


def _golden_min(f, lo: float, hi: float, iters: int = 60) -> float:
    """Minimiser of a unimodal f on [lo, hi] by golden-section search (to ~1e-12 of the interval)."""
    a, b = lo, hi
    c, d = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + GOLDEN * (b - a)
            fd = f(d)
    return 0.5 * (a + b)
