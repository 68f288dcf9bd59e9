"""A guard on every learned error model of the ballbot MPC: its prediction is bounded to
the range of errors its training data showed.

Why: the MPC optimises through the model. A trigonometric model adapted on a few noisy
samples (above all the single-task SSGP, fitted to one trajectory with large prior
variances and high frequencies) predicts errors of tens of m/s^2 a short way from where it
was fitted; the MPC then exploits that fake dynamics (the arm whips, the base falls).
Each component's prediction passes through a smooth clip to [low, high], the range of the
training tasks' measured errors widened by a margin (`prediction_bounds`): inside, the
prediction is unchanged (to within `smoothness * log 2` at the edges); outside it saturates.
Optionally (`z_low`, `z_high`) the prediction also fades to the middle of its bounds outside
the box of the training inputs (`domain_weight`): a frequency the training tasks could not
resolve on an input they barely moved otherwise flips the prediction between its bounds.
A learned model is thus never trusted beyond what it was trained on; a model that stays
inside its data (offset, a good multi-task fit) is not affected.
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np

from robot_stack.learning.error_model import ErrorModel


def prediction_bounds(y_min: Sequence[float], y_max: Sequence[float], margin: float,
                      min_width: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) per component: the training range [y_min, y_max] (at least min_width wide,
    about its middle) widened by margin * width on each side."""
    y_min, y_max = np.asarray(y_min, dtype=float), np.asarray(y_max, dtype=float)
    if y_min.shape != y_max.shape or not (np.all(np.isfinite(y_min)) and np.all(np.isfinite(y_max))):
        raise ValueError(f"y_min and y_max must be finite and of one shape, got {y_min}, {y_max}")
    if np.any(y_max < y_min):
        raise ValueError(f"y_max must be >= y_min, got {y_min}, {y_max}")
    if not (np.isfinite(margin) and margin >= 0) or not (np.isfinite(min_width) and min_width > 0):
        raise ValueError(f"margin must be >= 0 and min_width > 0, got {margin}, {min_width}")
    width = np.maximum(y_max - y_min, min_width)
    mid = 0.5 * (y_min + y_max)
    return mid - (0.5 + margin) * width, mid + (0.5 + margin) * width


def domain_weight(z: Any, low: np.ndarray, high: np.ndarray, softness: np.ndarray) -> Any:
    """exp(-sum_i (d_i / s_i)^2), d_i the distance of z_i outside [low_i, high_i] (0 inside).

    Exactly 1 inside the box, a Gaussian fade outside, continuously differentiable.
    z: (d,) / (N, d) numpy, or a CasADi column (d, 1).
    """
    if isinstance(z, (ca.SX, ca.MX, ca.DM)):
        lo, hi, s = (ca.DM(np.asarray(a, float).reshape(-1, 1)) for a in (low, high, softness))
        d = (ca.fmax(z - hi, 0) + ca.fmax(lo - z, 0)) / s
        return ca.exp(-ca.sumsqr(d))
    z = np.asarray(z, dtype=float)
    d = (np.maximum(z - high, 0.0) + np.maximum(low - z, 0.0)) / softness
    return np.exp(-np.sum(d * d, axis=-1))


def _softplus_np(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0) + np.log1p(np.exp(-np.abs(x)))


def _softplus_ca(x: Any) -> Any:
    return ca.fmax(x, 0.0) + ca.log1p(ca.exp(-ca.fabs(x)))


def soft_clip(e: Any, low: np.ndarray, high: np.ndarray, smoothness: np.ndarray) -> Any:
    """e - s softplus((e - high) / s) + s softplus((low - e) / s), elementwise (numpy or CasADi).

    Identity inside [low, high] up to s log 2 at the edges, saturating at low / high outside,
    smooth everywhere (the MPC differentiates it).
    """
    if isinstance(e, (ca.SX, ca.MX, ca.DM)):
        lo, hi, s = (ca.DM(np.asarray(a, float).reshape(-1, 1)) for a in (low, high, smoothness))
        return e - s * _softplus_ca((e - hi) / s) + s * _softplus_ca((lo - e) / s)
    e = np.asarray(e, dtype=float)
    return e - smoothness * _softplus_np((e - high) / smoothness) + smoothness * _softplus_np((low - e) / smoothness)


class BoundedErrorModel(ErrorModel):
    """An ErrorModel whose mean prediction (numpy and CasADi) is `soft_clip`ped to [low, high].

    Same components, parameters and K layout as the wrapped model (the Kalman filter adapts
    K of the unbounded linear model; the MPC sees the bounded prediction).
    """

    def __init__(self, model: ErrorModel, low: Sequence[float], high: Sequence[float],
                 smoothness_fraction: float, z_low: Sequence[float] | None = None,
                 z_high: Sequence[float] | None = None, z_softness_fraction: float = 0.1) -> None:
        super().__init__(components=model.components, input_names=list(model.input_names),
                         output_names=list(model.output_names), task_names=list(model.task_names),
                         method=model.method, info=dict(model.info))
        low, high = np.asarray(low, dtype=float).ravel(), np.asarray(high, dtype=float).ravel()
        n = model.n_outputs
        if low.shape != (n,) or high.shape != (n,):
            raise ValueError(f"low and high need {n} entries (one per component), got {low.shape}, {high.shape}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValueError(f"bounds must be finite with high > low, got low {low}, high {high}")
        if not 0 < smoothness_fraction < 0.5:
            raise ValueError(f"smoothness_fraction must be in (0, 0.5), got {smoothness_fraction}")
        self.low, self.high = low, high
        self.center = 0.5 * (low + high)
        self.smoothness = smoothness_fraction * (high - low)
        self.z_low = self.z_high = self.z_softness = None
        if (z_low is None) != (z_high is None):
            raise ValueError("give both z_low and z_high (the input domain) or neither")
        if z_low is not None:
            z_low, z_high = np.asarray(z_low, dtype=float).ravel(), np.asarray(z_high, dtype=float).ravel()
            d = model.input_dim
            if z_low.shape != (d,) or z_high.shape != (d,) or not np.all(z_high > z_low) \
                    or not (np.all(np.isfinite(z_low)) and np.all(np.isfinite(z_high))):
                raise ValueError(f"z_low, z_high must be {d} finite entries with z_high > z_low")
            if not 0 < z_softness_fraction < 0.5:
                raise ValueError(f"z_softness_fraction must be in (0, 0.5), got {z_softness_fraction}")
            self.z_low, self.z_high = z_low, z_high
            self.z_softness = z_softness_fraction * (z_high - z_low)

    def casadi_mean(self, z_col: Any, k_stacked: Any) -> Any:
        e = soft_clip(super().casadi_mean(z_col, k_stacked), self.low, self.high, self.smoothness)
        if self.z_low is None:
            return e
        c = ca.DM(self.center.reshape(-1, 1))
        return c + domain_weight(z_col, self.z_low, self.z_high, self.z_softness) * (e - c)

    def bounded(self, e: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """The guard applied to raw predictions e (N, n_e) or (n_e,) at inputs z (N, d) / (d,)
        (z needed when the model has an input domain)."""
        e = soft_clip(e, self.low, self.high, self.smoothness)
        if self.z_low is None:
            return e
        if z is None:
            raise ValueError("z is needed: this guard fades the prediction outside its input domain")
        w = np.asarray(domain_weight(z, self.z_low, self.z_high, self.z_softness))
        return self.center + (w[..., None] if np.ndim(e) > np.ndim(w) else w) * (e - self.center)

    def predict(self, z: np.ndarray, include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Prior predictive mean (bounded) and the unbounded model's variance."""
        mean, var = super().predict(z, include_noise)
        zz = self._check_z(z)
        if self.n_outputs == 1:
            return self.bounded(mean[:, None], zz)[:, 0], var
        return self.bounded(mean, zz), var
