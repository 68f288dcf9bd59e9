"""The constant feature phi(z) = 1: an adaptive offset (offset-free MPC baseline, B3)."""

from __future__ import annotations

from typing import Any

import numpy as np

from robot_stack.learning.feature_map import ArrayOps, FeatureMap


class ConstantFeatures(FeatureMap):
    kind = "constant"

    @property
    def n_features(self) -> int:
        return 1

    def get_params(self) -> np.ndarray:
        return np.zeros(0)

    def with_params(self, theta: np.ndarray) -> "ConstantFeatures":
        if np.asarray(theta).size != 0:
            raise ValueError("ConstantFeatures has no parameters")
        return ConstantFeatures(self.input_dim)

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        return ops.ones(ops.rows(z))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "input_dim": self.input_dim}

    @classmethod
    def from_dict(cls, d: dict) -> "ConstantFeatures":
        return cls(int(d["input_dim"]))
