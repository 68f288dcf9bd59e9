"""The trained error model: per output component a feature map and the prior of K.

`ErrorModel` is what training returns, what the MPC embeds (through its CasADi
features) and what `KalmanAdapter` adapts. It is saved as one self-describing,
versioned JSON file (floats written exactly, so a round trip changes nothing).

Variances, not standard deviations: `prior_var` is diag(Sigma_K) = lambda and
`noise_var` the measurement-noise variance sigma_w of each training task, in the
squared units of y (the paper writes both as variances).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from robot_stack import __version__
from robot_stack.learning.constant_features import ConstantFeatures
from robot_stack.learning.feature_map import FeatureMap
from robot_stack.learning.mlp_features import MLPFeatures
from robot_stack.learning.trig_features import TrigFeatures

FILE_FORMAT = "robot_stack.error_model"
FILE_VERSION = 1
FEATURE_KINDS: dict[str, Any] = {
    TrigFeatures.kind: TrigFeatures,
    ConstantFeatures.kind: ConstantFeatures,
    MLPFeatures.kind: MLPFeatures,
}


@dataclass
class ComponentModel:
    """One error component e^j: features, prior N(prior_mean, diag(prior_var)), task noise variances."""

    features: FeatureMap
    prior_var: np.ndarray
    noise_var: np.ndarray
    prior_mean: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = self.features.n_features
        self.prior_var = np.asarray(self.prior_var, dtype=float).ravel()
        self.noise_var = np.atleast_1d(np.asarray(self.noise_var, dtype=float)).ravel()
        self.prior_mean = (np.zeros(p) if self.prior_mean is None
                           else np.asarray(self.prior_mean, dtype=float).ravel())
        if self.prior_var.shape != (p,) or self.prior_mean.shape != (p,):
            raise ValueError(f"prior_var and prior_mean must have {p} entries (one per feature)")
        if np.any(self.prior_var <= 0) or np.any(self.noise_var <= 0):
            raise ValueError("prior_var and noise_var must be positive")

    @property
    def n_features(self) -> int:
        return self.features.n_features

    @property
    def default_noise_var(self) -> float:
        """Noise variance for a new task before it is estimated: geometric mean over training tasks."""
        return float(np.exp(np.mean(np.log(self.noise_var))))

    def to_dict(self) -> dict:
        return {"features": self.features.to_dict(), "prior_var": self.prior_var.tolist(),
                "prior_mean": self.prior_mean.tolist(), "noise_var": self.noise_var.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "ComponentModel":
        kind = d["features"].get("kind")
        if kind not in FEATURE_KINDS:
            raise ValueError(f"unknown feature kind {kind!r}; this library knows {sorted(FEATURE_KINDS)}")
        return cls(features=FEATURE_KINDS[kind].from_dict(d["features"]),
                   prior_var=np.asarray(d["prior_var"]), noise_var=np.asarray(d["noise_var"]),
                   prior_mean=np.asarray(d["prior_mean"]))


@dataclass
class ErrorModel:
    """A multi-output error model e(z) ~ [phi^j(z)' K^j]_j with Gaussian priors on each K^j."""

    components: list[ComponentModel]
    input_names: list[str]
    output_names: list[str]
    task_names: list[str] = field(default_factory=list)
    method: str = "unknown"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.components:
            raise ValueError("an ErrorModel needs at least one component")
        d = self.components[0].features.input_dim
        if any(c.features.input_dim != d for c in self.components):
            raise ValueError("all components must take the same input locations z")
        if len(self.input_names) != d:
            raise ValueError(f"input_names has {len(self.input_names)} names for inputs of dimension {d}")
        if len(self.output_names) != len(self.components):
            raise ValueError("output_names needs one name per component")

    # -- sizes ----------------------------------------------------------------
    @property
    def input_dim(self) -> int:
        return self.components[0].features.input_dim

    @property
    def n_outputs(self) -> int:
        return len(self.components)

    @property
    def n_features(self) -> int:
        """Features of the first component (all components, see `feature_sizes`)."""
        return self.components[0].n_features

    @property
    def feature_sizes(self) -> list[int]:
        return [c.n_features for c in self.components]

    @property
    def n_parameters(self) -> int:
        """Length of the stacked coefficient vector [K^1; ...; K^n_e] (the MPC's parameter block)."""
        return int(sum(self.feature_sizes))

    # -- numpy evaluation --------------------------------------------------------
    def _check_z(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        if z.ndim == 1:
            z = z.reshape(1, -1) if self.input_dim > 1 or z.size == 1 else z.reshape(-1, 1)
        if z.ndim != 2 or z.shape[1] != self.input_dim:
            raise ValueError(f"z must have shape (N, {self.input_dim}), got {np.shape(z)}")
        if not np.all(np.isfinite(z)):
            raise ValueError("z contains NaN or inf")
        return z

    def features(self, z: np.ndarray, component: int = 0) -> np.ndarray:
        """Features phi^j(z) (N, n_features) of one component (default the first)."""
        return self.components[component].features.numpy(self._check_z(z))

    def predict(self, z: np.ndarray, include_noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Prior predictive mean and variance of e(z), before any adaptation.

        Shapes (N,) for one component, (N, n_e) for several. With include_noise the
        default noise variance of each component is added (the predictive of y).
        """
        z = self._check_z(z)
        means, vars_ = [], []
        for c in self.components:
            phi = c.features.numpy(z)
            means.append(phi @ c.prior_mean)
            v = (phi * phi) @ c.prior_var
            vars_.append(v + (c.default_noise_var if include_noise else 0.0))
        return _stack(means), _stack(vars_)

    # -- CasADi (what the MPC embeds) ---------------------------------------------
    def casadi_features(self, z_col: Any) -> list:
        """Per component, the CasADi feature column (n_features_j, 1) at z_col (d, 1)."""
        return [c.features.casadi_column(z_col) for c in self.components]

    def casadi_mean(self, z_col: Any, k_stacked: Any) -> Any:
        """e_hat(z) = [phi^j(z)' K^j]_j as a CasADi column (n_e, 1); k_stacked has n_parameters rows."""
        if k_stacked.shape[0] != self.n_parameters:
            raise ValueError(f"k_stacked must have {self.n_parameters} rows, got {k_stacked.shape}")
        out, i = [], 0
        for phi in self.casadi_features(z_col):
            n = phi.shape[0]
            out.append(ca.dot(phi, k_stacked[i:i + n]))
            i += n
        return ca.vertcat(*out)

    def stacked_prior_mean(self) -> np.ndarray:
        """[m0^1; ...; m0^n_e]: the coefficients an unadapted controller uses."""
        return np.concatenate([c.prior_mean for c in self.components])

    # -- file ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": FILE_FORMAT, "format_version": FILE_VERSION, "library_version": __version__,
                "method": self.method, "input_names": list(self.input_names),
                "output_names": list(self.output_names), "task_names": list(self.task_names),
                "components": [c.to_dict() for c in self.components], "info": _jsonable(self.info)}

    def save(self, path: str | os.PathLike) -> None:
        """Write the model to `path` (JSON); the parent directory must exist."""
        text = json.dumps(self.to_dict(), indent=1)
        tmp = f"{os.fspath(path)}.tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)

    @classmethod
    def from_dict(cls, d: dict, source: str = "<dict>") -> "ErrorModel":
        if not isinstance(d, dict) or d.get("format") != FILE_FORMAT:
            raise ValueError(f"{source} is not a robot_stack error-model file (no format '{FILE_FORMAT}')")
        version = d.get("format_version")
        if version != FILE_VERSION:
            raise ValueError(f"{source} has error-model format version {version!r}; this library "
                             f"(robot_stack {__version__}) reads version {FILE_VERSION}")
        return cls(components=[ComponentModel.from_dict(c) for c in d["components"]],
                   input_names=list(d["input_names"]), output_names=list(d["output_names"]),
                   task_names=list(d.get("task_names", [])), method=str(d.get("method", "unknown")),
                   info=dict(d.get("info", {})))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ErrorModel":
        """Read a model written by `save`; a clear ValueError for a foreign, broken or newer file."""
        try:
            with open(path, encoding="utf-8") as f:
                d = json.load(f)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path} is not valid JSON: {exc}") from exc
        return cls.from_dict(d, source=os.fspath(path))

    def __repr__(self) -> str:
        return (f"ErrorModel(method={self.method!r}, inputs={self.input_names}, outputs={self.output_names}, "
                f"features={self.feature_sizes}, tasks={self.task_names})")


def _stack(cols: list[np.ndarray]) -> np.ndarray:
    return cols[0] if len(cols) == 1 else np.column_stack(cols)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x
