"""Measurement noise on every sensor channel, seeded.

A task's `[noise]` table gives one standard deviation per channel (units of the channel;
0 switches it off); every channel the plant outputs must have one. Gaussian, white, i.i.d.
per sample and component. The orientation channel `imu_quat_wxyz` is perturbed by a
random rotation: q_noisy = q * exp(delta / 2), delta ~ N(0, sigma^2 I_3) [rad] in the body
frame.
"""

from __future__ import annotations

import math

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
        """Add noise to `readings` (in place): one Gaussian draw for all channels."""
        sizes = [3 if name == QUAT_CHANNEL else readings[name].size for name in self.sigma]
        draw = self.rng.standard_normal(sum(sizes))
        start = 0
        for (name, sigma), size in zip(self.sigma.items(), sizes):
            stop = start + size
            if sigma == 0.0:
                start = stop
                continue
            if name == QUAT_CHANNEL:
                # on floats (a 4-vector: numpy's per-element overhead would dominate)
                noise = draw[start:stop] * sigma
                angle = math.sqrt(float(noise @ noise))
                n0, n1, n2 = noise.tolist()
                half = 0.5 * angle
                c = math.sin(half) / angle if angle > 0.0 else 0.0
                q = quat_wxyz_multiply(readings[name].tolist(), (math.cos(half), n0 * c, n1 * c, n2 * c))
                readings[name] = q / math.sqrt(float(q @ q))
            else:
                value = readings[name]
                readings[name] = value + (draw[start:stop] * sigma).reshape(value.shape)
            start = stop
