"""Trigonometric features with E shared frequency vectors (paper Sec. II-A).

phi(z) = [sin(2 pi w_1.z), ..., sin(2 pi w_E.z), cos(2 pi w_1.z), ..., cos(2 pi w_E.z)]
(2E features), optionally followed by a constant 1 (`bias=True`, 2E + 1 features).
Frequencies are in cycles per unit of z.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robot_stack.learning.feature_map import TWO_PI, ArrayOps, FeatureMap


class TrigFeatures(FeatureMap):
    kind = "trig"

    def __init__(self, omega: np.ndarray, bias: bool = False) -> None:
        omega = np.atleast_2d(np.asarray(omega, dtype=float))
        if omega.ndim != 2 or omega.shape[0] < 1:
            raise ValueError(f"omega must have shape (E, d) with E >= 1, got {omega.shape}")
        if not np.all(np.isfinite(omega)):
            raise ValueError("omega contains NaN or inf")
        super().__init__(omega.shape[1])
        self.omega = omega.copy()
        self.bias = bool(bias)

    @property
    def n_frequencies(self) -> int:
        return self.omega.shape[0]

    @property
    def n_features(self) -> int:
        return 2 * self.n_frequencies + (1 if self.bias else 0)

    def get_params(self) -> np.ndarray:
        return self.omega.flatten(order="F")

    def with_params(self, theta: np.ndarray) -> "TrigFeatures":
        theta = np.asarray(theta, dtype=float)
        return TrigFeatures(theta.reshape(self.omega.shape, order="F"), bias=self.bias)

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        omega = ops.reshape(theta, self.n_frequencies, self.input_dim)
        phase = TWO_PI * ops.matmul(z, omega.T)
        cols = [ops.sin(phase), ops.cos(phase)]
        if self.bias:
            cols.append(ops.ones(ops.rows(z)))
        return ops.hcat(cols)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "omega": self.omega.tolist(), "bias": self.bias}

    @classmethod
    def from_dict(cls, d: dict) -> "TrigFeatures":
        return cls(np.asarray(d["omega"], dtype=float), bias=bool(d.get("bias", False)))
