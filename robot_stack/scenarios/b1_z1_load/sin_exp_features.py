"""The ground-truth feature map of the sin + exp load task: phi(z) = [sin(2 pi w.z), cos(2 pi w.z), exp(k.z)].

With z = [z0, z0_dot] (load height above the task's `height_offset`, m; its rate, m/s)
the plant's force a sin(-2 pi wbar z0) + b exp(k . [z0, z0_dot]) (sim_bridge/disturbances.py,
`load_force_sine_exp`) is phi(z) . K exactly, with w = [-wbar, 0] (load_object.ground_truth_model
gives K). Only the ground-truth controller uses it: it is never trained, so `get_params` is
empty and the map is not registered for ErrorModel.load. The learning library's ArrayOps has
no exp, so the formula picks numpy's or CasADi's by the back-end it is given.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robot_stack.learning.feature_map import NUMPY_OPS, TWO_PI, ArrayOps, FixedFeatureMap


class SinExpFeatures(FixedFeatureMap):
    kind = "sin_exp_ground_truth"

    def __init__(self, omega: np.ndarray, exponent: np.ndarray) -> None:
        omega = np.asarray(omega, dtype=float).reshape(-1)
        exponent = np.asarray(exponent, dtype=float).reshape(-1)
        if omega.shape != exponent.shape or not np.all(np.isfinite(omega)) or not np.all(np.isfinite(exponent)):
            raise ValueError(f"omega {omega} and exponent {exponent} must be finite vectors of one length")
        super().__init__(omega.size)
        self.omega, self.exponent = omega, exponent

    @property
    def n_features(self) -> int:
        return 3

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        exp = np.exp if ops is NUMPY_OPS else ca.exp
        phase = TWO_PI * ops.matmul(z, self.omega.reshape(-1, 1))
        return ops.hcat([ops.sin(phase), ops.cos(phase), exp(ops.matmul(z, self.exponent.reshape(-1, 1)))])

    def to_dict(self) -> dict:
        return {"kind": self.kind, "omega": self.omega.tolist(), "exponent": self.exponent.tolist()}
