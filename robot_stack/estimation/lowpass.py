"""First-order low-pass filter on a vector signal, exact for any (variable) step dt."""

from __future__ import annotations

import math

import numpy as np


class LowPass:
    """y' = 2 pi f_c (x - y), x held over each step: y_k = y_{k-1} + (1 - exp(-2 pi f_c dt)) (x_k - y_{k-1}).

    `cutoff_hz` = 0 switches the filter off (output = input). The first sample initialises y.
    """

    def __init__(self, cutoff_hz: float) -> None:
        cutoff_hz = float(cutoff_hz)
        if not math.isfinite(cutoff_hz) or cutoff_hz < 0:
            raise ValueError(f"cutoff_hz must be finite and >= 0, got {cutoff_hz}")
        self.cutoff_hz = cutoff_hz
        self.value: np.ndarray | None = None

    def reset(self) -> None:
        self.value = None

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Filter sample x taken dt [s] (>= 0) after the previous one; returns a copy of y."""
        x = np.asarray(x, dtype=float)
        if self.cutoff_hz == 0.0 or self.value is None:
            self.value = x.copy()
        else:
            self.value = self.value + (1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)) * (x - self.value)
        return self.value.copy()
