"""Measurement noise on every sensor channel, seeded.

A task's `[noise]` table gives one standard deviation per channel (units of the channel;
0 switches it off); every channel the plant outputs must have one. Gaussian, white, i.i.d.
per sample and component. The orientation channel `imu_quat_wxyz` is perturbed by a
random rotation: q_noisy = q * exp(delta / 2), delta ~ N(0, sigma^2 I_3) [rad] in the body
frame.

One reading takes one Gaussian draw for all channels, in channel order (3 numbers for the
orientation, one per component for the others). The additive channels are handled as one
packed vector (the channels after one another, in channel order, the orientation left out):
`apply_packed` adds their noise with one multiply and one add, which is what the plant calls
each tick; `apply` does the same on a dict of readings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from robot_stack.config import Config, ConfigError

QUAT_CHANNEL = "imu_quat_wxyz"


@dataclass(frozen=True)
class NoiseLayout:
    """Where each channel sits in one draw and in the packed vector of the additive channels."""

    total: int                          # numbers drawn per reading
    quat_draws: slice | None            # the orientation's 3 draws (None: no orientation channel)
    packed: dict[str, slice]            # additive channel -> its entries of the packed vector
    packed_draws: slice | np.ndarray    # draw positions of the packed entries, in packed order
    sigma: np.ndarray                   # std per packed entry
    noisy: np.ndarray | None            # sigma > 0 per packed entry (None: every entry is noisy)


def _rotated(q: list[float], draw: list[float], sigma: float) -> np.ndarray:
    """The unit quaternion q * exp(delta / 2), delta = sigma * draw (3,) [rad], renormalised;
    on floats (numpy's per-call cost is most of it for 4-vectors), the sums in numpy's order."""
    n0, n1, n2 = draw[0] * sigma, draw[1] * sigma, draw[2] * sigma
    angle = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    half = 0.5 * angle
    c = math.sin(half) / angle if angle > 0.0 else 0.0
    aw, ax, ay, az = q
    bw, bx, by, bz = math.cos(half), n0 * c, n1 * c, n2 * c
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    return np.array([w / norm, x / norm, y / norm, z / norm])


class SensorNoise:
    """Adds noise to sensor readings (see the module docstring)."""

    def __init__(self, cfg: Config, channels: list[str], rng: np.random.Generator) -> None:
        missing = [c for c in channels if c not in cfg]
        if missing:
            raise ConfigError(f"{cfg.source}: key '{cfg._key(missing[0])}' is missing: table '{cfg.path}' is missing "
                              f"noise levels for {missing}")
        unknown = sorted(set(cfg.keys()) - set(channels))
        if unknown:
            raise ConfigError(f"{cfg.source}: key '{cfg._key(unknown[0])}': table '{cfg.path}' has noise for "
                              f"channels this plant does not output: {unknown} (channels: {channels})")
        self.sigma = {c: cfg.number(c, min=0.0) for c in channels}
        self.rng = rng
        self._layouts: dict[tuple[int, ...], NoiseLayout] = {}

    def layout(self, sizes: Mapping[str, int]) -> NoiseLayout:
        """The layout for channels of these sizes (entries; the orientation's is ignored), cached."""
        key = tuple(0 if name == QUAT_CHANNEL else int(sizes[name]) for name in self.sigma)
        found = self._layouts.get(key)
        if found is not None:
            return found
        draw = 0
        packed_start = 0
        quat_draws = None
        packed: dict[str, slice] = {}
        positions: list[int] = []
        sigma: list[float] = []
        for (name, s), size in zip(self.sigma.items(), key):
            if name == QUAT_CHANNEL:
                quat_draws = slice(draw, draw + 3)
                draw += 3
                continue
            packed[name] = slice(packed_start, packed_start + size)
            positions.extend(range(draw, draw + size))
            sigma.extend([s] * size)
            packed_start += size
            draw += size
        contiguous = positions == list(range(positions[0], positions[0] + len(positions))) if positions else True
        packed_draws = slice(positions[0], positions[0] + len(positions)) if positions and contiguous \
            else np.array(positions, dtype=np.intp)
        sigma_a = np.array(sigma)
        layout = NoiseLayout(draw, quat_draws, packed, packed_draws, sigma_a,
                             None if np.all(sigma_a > 0.0) else sigma_a > 0.0)
        self._layouts[key] = layout
        return layout

    def apply_packed(self, layout: NoiseLayout, quat_wxyz: np.ndarray | None, packed: np.ndarray) -> np.ndarray | None:
        """Draw one reading's noise: add it to `packed` (in place) and return the perturbed
        orientation (a new unit quaternion; `quat_wxyz` itself if its sigma is 0 or None if absent)."""
        draw = self.rng.standard_normal(layout.total)
        if layout.quat_draws is not None:
            sigma = self.sigma[QUAT_CHANNEL]
            if sigma != 0.0:
                quat_wxyz = _rotated(quat_wxyz.tolist(), draw[layout.quat_draws].tolist(), sigma)
        if packed.size:
            noise = draw[layout.packed_draws] * layout.sigma
            if layout.noisy is None:
                packed += noise
            else:
                np.add(packed, noise, out=packed, where=layout.noisy)
        return quat_wxyz

    def apply(self, readings: dict[str, np.ndarray]) -> None:
        """Add noise to `readings` (in place: each noisy channel is replaced by a new array)."""
        layout = self.layout({name: readings[name].size for name in self.sigma})
        packed = np.concatenate([np.asarray(readings[name], dtype=float).reshape(-1) for name in layout.packed]) \
            if layout.packed else np.zeros(0)
        quat = readings.get(QUAT_CHANNEL) if layout.quat_draws is not None else None
        quat = self.apply_packed(layout, quat, packed)
        if quat is not None:
            readings[QUAT_CHANNEL] = quat
        for name, where in layout.packed.items():
            if self.sigma[name] != 0.0:
                readings[name] = packed[where].reshape(np.shape(readings[name]))
