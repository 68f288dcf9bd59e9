"""Neural-network features (baseline B6): two tanh hidden layers and a linear last layer.

phi(z) = W3' tanh(W2' tanh(W1' z + b1) + b2) + b3, with L = n_features outputs.
The last layer's outputs are the features that a Bayesian linear layer (K)
combines; training is in `nn_training.py`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robot_stack.learning.feature_map import ArrayOps, FeatureMap


class MLPFeatures(FeatureMap):
    kind = "mlp"

    def __init__(self, input_dim: int, hidden: tuple[int, int], n_features: int,
                 theta: np.ndarray | None = None, seed: int = 0) -> None:
        super().__init__(input_dim)
        hidden = tuple(int(h) for h in hidden)
        if len(hidden) != 2 or min(hidden) < 1:
            raise ValueError(f"hidden must be two positive layer widths, got {hidden}")
        if int(n_features) < 1:
            raise ValueError(f"n_features must be >= 1, got {n_features}")
        self.hidden = hidden
        self._n_features = int(n_features)
        self._shapes = [(input_dim, hidden[0]), (hidden[0],), (hidden[0], hidden[1]), (hidden[1],),
                        (hidden[1], self._n_features), (self._n_features,)]
        size = sum(int(np.prod(s)) for s in self._shapes)
        if theta is None:
            theta = self._glorot_init(np.random.default_rng(seed))
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != size:
            raise ValueError(f"theta must have {size} entries for these layer sizes, got {theta.size}")
        if not np.all(np.isfinite(theta)):
            raise ValueError("theta contains NaN or inf")
        self.theta = theta.copy()

    def _glorot_init(self, rng: np.random.Generator) -> np.ndarray:
        parts = []
        for shape in self._shapes:
            if len(shape) == 2:
                limit = np.sqrt(6.0 / (shape[0] + shape[1]))
                parts.append(rng.uniform(-limit, limit, size=shape).flatten(order="F"))
            else:
                parts.append(np.zeros(shape))
        return np.concatenate(parts)

    @property
    def n_features(self) -> int:
        return self._n_features

    def get_params(self) -> np.ndarray:
        return self.theta.copy()

    def with_params(self, theta: np.ndarray) -> "MLPFeatures":
        return MLPFeatures(self.input_dim, self.hidden, self._n_features, theta=theta)

    def _unpack(self, theta: Any, ops: ArrayOps) -> list:
        out, i = [], 0
        for shape in self._shapes:
            n = int(np.prod(shape))
            block = theta[i:i + n]
            out.append(ops.reshape(block, shape[0], shape[1]) if len(shape) == 2 else block)
            i += n
        return out

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        w1, b1, w2, b2, w3, b3 = self._unpack(theta, ops)
        h1 = ops.tanh(ops.add_row(ops.matmul(z, w1), b1))
        h2 = ops.tanh(ops.add_row(ops.matmul(h1, w2), b2))
        return ops.add_row(ops.matmul(h2, w3), b3)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "input_dim": self.input_dim, "hidden": list(self.hidden),
                "n_features": self._n_features, "theta": self.theta.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "MLPFeatures":
        return cls(int(d["input_dim"]), tuple(d["hidden"]), int(d["n_features"]),
                   theta=np.asarray(d["theta"], dtype=float))
