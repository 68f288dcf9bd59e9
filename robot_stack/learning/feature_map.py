"""The feature-map interface: one definition, evaluated by numpy or by CasADi.

A feature map phi(z) turns input locations z (N, d) into features (N, n_features).
Each map writes its formula once, in `_evaluate(z, theta, ops)`, against a small
set of array operations (`ops`); `NUMPY_OPS` evaluates it on arrays, `CASADI_OPS`
builds the same expression from CasADi SX/MX symbols (what the MPC embeds and
what the training objectives differentiate). `theta` is the flat vector of the
map's trainable parameters (frequencies, network weights), unpacked column-major
in both back-ends so the two agree element for element.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class ArrayOps:
    """The operations a feature formula may use; one instance per back-end."""

    matmul: Callable[[Any, Any], Any]
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    tanh: Callable[[Any], Any]
    hcat: Callable[[list], Any]
    add_row: Callable[[Any, Any], Any]      # X (N, k) + row vector b (k,) on every row
    ones: Callable[[int], Any]              # (N, 1) column of ones
    reshape: Callable[[Any, int, int], Any]  # column-major reshape of a flat vector
    rows: Callable[[Any], int]


def _np_reshape(v: np.ndarray, r: int, c: int) -> np.ndarray:
    return np.asarray(v).reshape((r, c), order="F")


NUMPY_OPS = ArrayOps(
    matmul=np.matmul,
    sin=np.sin,
    cos=np.cos,
    tanh=np.tanh,
    hcat=lambda xs: np.hstack(xs),
    add_row=lambda x, b: x + np.asarray(b).reshape(1, -1),
    ones=lambda n: np.ones((n, 1)),
    reshape=_np_reshape,
    rows=lambda x: x.shape[0],
)

CASADI_OPS = ArrayOps(
    matmul=ca.mtimes,
    sin=ca.sin,
    cos=ca.cos,
    tanh=ca.tanh,
    hcat=lambda xs: ca.horzcat(*xs),
    add_row=lambda x, b: x + ca.repmat(ca.reshape(b, 1, -1), x.shape[0], 1),
    ones=lambda n: ca.DM.ones(n, 1),
    reshape=lambda v, r, c: ca.reshape(v, r, c),
    rows=lambda x: x.shape[0],
)

TWO_PI = 2.0 * math.pi


class FeatureMap(ABC):
    """phi: R^d -> R^n_features, with trainable parameters theta (possibly none)."""

    kind: ClassVar[str]

    def __init__(self, input_dim: int) -> None:
        if int(input_dim) < 1:
            raise ValueError(f"input_dim must be >= 1, got {input_dim}")
        self.input_dim = int(input_dim)

    # -- what each map defines --------------------------------------------
    @property
    @abstractmethod
    def n_features(self) -> int:
        """Number of features (columns of phi)."""

    @abstractmethod
    def get_params(self) -> np.ndarray:
        """The trainable parameters as one flat float vector (column-major blocks)."""

    @abstractmethod
    def with_params(self, theta: np.ndarray) -> "FeatureMap":
        """A copy of this map with parameters `theta` (same layout as get_params)."""

    @abstractmethod
    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        """The formula: features of the rows of z (N, d) given parameters theta."""

    @abstractmethod
    def to_dict(self) -> dict:
        """JSON-ready description (kind, sizes, parameters)."""

    # -- shared --------------------------------------------------------------
    @property
    def n_params(self) -> int:
        return int(self.get_params().size)

    def numpy(self, z: np.ndarray) -> np.ndarray:
        """Features of z (N, d) or (d,) as a float array (N, n_features)."""
        z = np.asarray(z, dtype=float)
        if z.ndim == 1:
            z = z.reshape(1, -1)
        if z.ndim != 2 or z.shape[1] != self.input_dim:
            raise ValueError(f"z must have shape (N, {self.input_dim}), got {z.shape}")
        out = self._evaluate(z, self.get_params(), NUMPY_OPS)
        return np.asarray(out, dtype=float).reshape(z.shape[0], self.n_features)

    def casadi(self, z: Any, theta: Any = None) -> Any:
        """Features of the rows of a CasADi matrix z (N, d): a CasADi matrix (N, n_features).

        With `theta` a CasADi symbol of length n_params the expression depends on
        it (training); by default the map's own parameters are embedded as numbers.
        """
        if z.shape[1] != self.input_dim:
            raise ValueError(f"z must have {self.input_dim} columns, got shape {z.shape}")
        if theta is None:
            theta = ca.DM(self.get_params())
        return self._evaluate(z, theta, CASADI_OPS)

    def casadi_column(self, z_col: Any) -> Any:
        """Features of one input location given as a CasADi column (d, 1): a column (n_features, 1)."""
        if z_col.shape != (self.input_dim, 1):
            raise ValueError(f"z must be a ({self.input_dim}, 1) column, got {z_col.shape}")
        return self.casadi(z_col.T).T

    def __repr__(self) -> str:
        return f"{type(self).__name__}(input_dim={self.input_dim}, n_features={self.n_features})"


class FixedFeatureMap(FeatureMap):
    """A feature map without trainable parameters (a constant, a model's known basis): theta is empty."""

    def get_params(self) -> np.ndarray:
        return np.zeros(0)

    def with_params(self, theta: np.ndarray) -> "FixedFeatureMap":
        """This map itself (it is immutable); ValueError for a non-empty theta."""
        if np.asarray(theta).size != 0:
            raise ValueError(f"{type(self).__name__} has no trainable parameters")
        return self
