"""`SwingTrajectory`: a swing foot's path from lift-off to its foothold, with velocity and
acceleration for the WBC's feed-forward.

Over the swing phase s = (t - t_liftoff) / duration_s in [0, 1], with the quintic
smoothstep b(u) = 10 u^3 - 15 u^4 + 6 u^5 (b(0) = 0, b(1) = 1, b' = b'' = 0 at both ends):

    x, y:  p0 + (p1 - p0) b(r),   r = clip((s - d) / (1 - 2 d), 0, 1)
    z:     z0 + (z_apex - z0) b(2 s)          for s <= 1/2
           z_apex + (z1 - z_apex) b(2 s - 1)  for s >  1/2,   z_apex = max(z0, z1) + apex_height_m

Position, velocity and acceleration are continuous everywhere (C2), velocity and
acceleration are zero at lift-off and touch-down (the foot leaves and meets the ground at
rest), and z peaks at z_apex at mid-swing. World axes, SI units. d = `xy_delay` in
[0, 1/2): the fraction of the swing at each end in which the foot moves only vertically
(it lifts before it moves, and lands after it stopped: no drag at lift-off or touch-down);
0 moves x, y over the whole swing.
"""

from __future__ import annotations

import math

import numpy as np


def _smoothstep(u):
    """b(u), b'(u), b''(u) of the quintic smoothstep, u in [0, 1] (a float or an array)."""
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
            30.0 * u2 * (1.0 - 2.0 * u + u2),
            60.0 * u * (1.0 - 3.0 * u + 2.0 * u2))


class SwingTrajectory:
    """One swing: lift-off position -> foothold over `duration_s`, apex `apex_height_m`
    above the higher end point."""

    def __init__(self, start_world: np.ndarray, end_world: np.ndarray, duration_s: float,
                 apex_height_m: float, xy_delay: float = 0.0) -> None:
        """start_world, end_world (3,) m: the foot at lift-off and its foothold; duration_s > 0
        (s): the swing's duration; apex_height_m >= 0 (m); xy_delay in [0, 1/2) (module docstring)."""
        self.start_world = np.asarray(start_world, dtype=float).copy()
        self.end_world = np.asarray(end_world, dtype=float).copy()
        for name, value in (("start_world", self.start_world), ("end_world", self.end_world)):
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s must be > 0, got {duration_s}")
        if not (math.isfinite(apex_height_m) and apex_height_m >= 0):
            raise ValueError(f"apex_height_m must be >= 0, got {apex_height_m}")
        if not (math.isfinite(xy_delay) and 0.0 <= xy_delay < 0.5):
            raise ValueError(f"xy_delay must be in [0, 0.5), got {xy_delay}")
        self.xy_delay = float(xy_delay)
        self.duration_s = float(duration_s)
        self.apex_height_m = float(apex_height_m)
        self.apex_z_m = max(self.start_world[2], self.end_world[2]) + self.apex_height_m

    def at_phase(self, phase: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position m, velocity m/s, acceleration m/s^2) in world axes at swing phase(s)
        `phase` (scalar: (3,) each; (m,): (m, 3) each). A phase outside [0, 1] is clamped:
        the foot rests at its end points."""
        if isinstance(phase, (float, int)) or (isinstance(phase, np.ndarray) and phase.ndim == 0):
            return self._at_scalar_phase(float(phase))
        s = np.asarray(phase, dtype=float)
        if not np.all(np.isfinite(s)):
            raise ValueError("phase must be finite")
        inside = (s > 0.0) & (s < 1.0)
        s = np.clip(s, 0.0, 1.0)
        p0, p1, T = self.start_world, self.end_world, self.duration_s
        d = self.xy_delay
        scale = 1.0 / (1.0 - 2.0 * d)
        b, db, ddb = _smoothstep(np.clip((s - d) * scale, 0.0, 1.0))
        pos = p0 + np.multiply.outer(b, p1 - p0)
        vel = np.multiply.outer(db * scale, p1 - p0) / T
        acc = np.multiply.outer(ddb * scale**2, p1 - p0) / T**2
        rising = s <= 0.5
        u = np.where(rising, 2.0 * s, 2.0 * s - 1.0)
        z_from = np.where(rising, p0[2], self.apex_z_m)
        z_to = np.where(rising, self.apex_z_m, p1[2])
        bz, dbz, ddbz = _smoothstep(u)
        pos[..., 2] = z_from + (z_to - z_from) * bz
        vel[..., 2] = (z_to - z_from) * dbz * 2.0 / T
        acc[..., 2] = (z_to - z_from) * ddbz * 4.0 / T**2
        vel = np.where(np.expand_dims(inside, -1), vel, 0.0)
        acc = np.where(np.expand_dims(inside, -1), acc, 0.0)
        return pos, vel, acc

    def _at_scalar_phase(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`at_phase` of one phase on floats (a 400 Hz caller evaluates one per swing foot a tick):
        the same operations in the same order as the array form, so the same numbers."""
        if not math.isfinite(s):
            raise ValueError("phase must be finite")
        inside = 0.0 < s < 1.0
        s = min(max(s, 0.0), 1.0)
        p0, p1, T = self.start_world, self.end_world, self.duration_s
        d = self.xy_delay
        scale = 1.0 / (1.0 - 2.0 * d)
        b, db, ddb = _smoothstep(min(max((s - d) * scale, 0.0), 1.0))
        diff = p1 - p0
        pos = p0 + b * diff
        if s <= 0.5:
            u, z_from, z_to = 2.0 * s, float(p0[2]), self.apex_z_m
        else:
            u, z_from, z_to = 2.0 * s - 1.0, self.apex_z_m, float(p1[2])
        bz, dbz, ddbz = _smoothstep(u)
        pos[2] = z_from + (z_to - z_from) * bz
        if not inside:
            return pos, np.zeros(3), np.zeros(3)
        vel = (db * scale) * diff / T
        acc = (ddb * scale**2) * diff / T**2
        vel[2] = (z_to - z_from) * dbz * 2.0 / T
        acc[2] = (z_to - z_from) * ddbz * 4.0 / T**2
        return pos, vel, acc

    def at_time(self, t_since_liftoff_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`at_phase` of t_since_liftoff_s / duration_s (s since lift-off)."""
        return self.at_phase(np.asarray(t_since_liftoff_s, dtype=float) / self.duration_s)
