"""Measurement noise on every sensor channel, seeded.

A task's `[noise]` table gives one standard deviation per channel (units of the channel;
0 switches it off); every channel the plant outputs must have one. Gaussian, white, i.i.d.
per sample and component. The orientation channel `imu_quat_wxyz` is perturbed by a
random rotation: q_noisy = q * exp(delta / 2), delta ~ N(0, sigma^2 I_3) [rad] in the body
frame.
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config, ConfigError
from robot_stack.models.state_conversion import quat_wxyz_multiply

QUAT_CHANNEL = "imu_quat_wxyz"


class SensorNoise:
    """Adds noise to a dict of sensor readings (in place)."""

    def __init__(self, cfg: Config, channels: list[str], rng: np.random.Generator) -> None:
        missing = [c for c in channels if c not in cfg]
        if missing:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}' is missing noise levels for {missing}")
        unknown = sorted(set(cfg.keys()) - set(channels))
        if unknown:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}' has noise for channels this plant "
                              f"does not output: {unknown} (channels: {channels})")
        self.sigma = {c: cfg.number(c, min=0.0) for c in channels}
        self.rng = rng

    def apply(self, readings: dict[str, np.ndarray]) -> None:
        for name, sigma in self.sigma.items():
            if sigma == 0.0:
                continue
            value = readings[name]
            if name == QUAT_CHANNEL:
                delta = self.rng.normal(0.0, sigma, 3)
                angle = np.linalg.norm(delta)
                axis = delta / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
                dq = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
                q = quat_wxyz_multiply(value, dq)
                readings[name] = q / np.linalg.norm(q)
            else:
                readings[name] = value + self.rng.normal(0.0, sigma, value.shape)
