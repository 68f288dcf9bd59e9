"""The constant feature phi(z) = 1: an adaptive offset (offset-free MPC baseline, B3)."""

from __future__ import annotations

from typing import Any

from robot_stack.learning.feature_map import ArrayOps, FixedFeatureMap


class ConstantFeatures(FixedFeatureMap):
    kind = "constant"

    @property
    def n_features(self) -> int:
        return 1

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        return ops.ones(ops.rows(z))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "input_dim": self.input_dim}

    @classmethod
    def from_dict(cls, d: dict) -> "ConstantFeatures":
        return cls(int(d["input_dim"]))
