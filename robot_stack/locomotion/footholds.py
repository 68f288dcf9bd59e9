"""Raibert-style footholds: where a swing foot should land (world axes, SI units).

For a foot touching down at t_td and standing for T_st (s):

    p_f,xy = c_xy + R_z(wz_cmd T_st / 2) r_xy + v_cmd,xy T_st / 2 + (k_v + k_cp) (v_xy - v_cmd,xy)
    p_f,z  = ground height,       k_cp = sqrt(h / g) with the capture-point term, else 0

c: the base position at touch-down (m); r: the hip's offset from the base at touch-down in
world axes (m); v, v_cmd: the base's measured and commanded horizontal velocity (m/s,
world axes); wz_cmd: commanded yaw rate (rad/s); k_v (s): the velocity-feedback gain;
h (m): the base height above the ground; g (m/s^2): gravity. The first three terms are the
hip's ground projection at mid-stance if the base follows the command (the offset turned by
the yaw of half a stance): the neutral point the leg swings symmetrically about. The last
term steps into a velocity error to cancel it.
"""

from __future__ import annotations

import math

import numpy as np


def _rotate_z(xy: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def command_velocity_world(vx_m_s: float, vy_m_s: float, yaw_rad: float) -> np.ndarray:
    """(2,) m/s, a heading-frame velocity command (vx forward, vy left) in world axes for a
    base at yaw `yaw_rad` (rad)."""
    return _rotate_z(np.array([vx_m_s, vy_m_s], dtype=float), yaw_rad)


def raibert_foothold(base_pos_world: np.ndarray, hip_offset_world: np.ndarray, v_world: np.ndarray,
                     v_cmd_world: np.ndarray, wz_cmd_rad_s: float, stance_s: float, k_v_s: float, *,
                     ground_height_m: float = 0.0, base_height_m: float | None = None,
                     gravity_m_s2: float | None = None) -> np.ndarray:
    """Footholds (3,) m (or (n, 3) for hip offsets (n, 3)) in world axes by the rule of the
    module docstring.

    base_pos_world (3,) m: base position at touch-down; hip_offset_world (3,) or (n, 3) m:
    hip - base at touch-down, world axes (only x, y are used); v_world, v_cmd_world (2,) or
    (3,) m/s: measured and commanded base velocity (only x, y are used); wz_cmd_rad_s (rad/s);
    stance_s (s): the coming stance's duration; k_v_s (s); ground_height_m (m): the
    footholds' z. base_height_m (m) and gravity_m_s2 (m/s^2), both or neither: add the
    capture-point term sqrt(h / g) (v - v_cmd)."""
    base = np.asarray(base_pos_world, dtype=float)
    offset = np.asarray(hip_offset_world, dtype=float)
    v = np.asarray(v_world, dtype=float)[:2]
    v_cmd = np.asarray(v_cmd_world, dtype=float)[:2]
    if base.shape != (3,) or offset.shape[-1:] != (3,) or offset.ndim > 2 or v.shape != (2,) or v_cmd.shape != (2,):
        raise ValueError("base_pos_world (3,), hip_offset_world (3,) or (n, 3), v_world and v_cmd_world "
                         "(2,) or (3,) expected")
    scalars = (wz_cmd_rad_s, stance_s, k_v_s, ground_height_m)
    arrays = (base, offset, v, v_cmd)
    if not all(math.isfinite(x) for x in scalars) or not all(np.all(np.isfinite(a)) for a in arrays):
        raise ValueError("raibert_foothold needs finite inputs")
    if stance_s < 0 or k_v_s < 0:
        raise ValueError(f"stance_s and k_v_s must be >= 0, got {stance_s}, {k_v_s}")
    if (base_height_m is None) != (gravity_m_s2 is None):
        raise ValueError("the capture-point term needs both base_height_m and gravity_m_s2")
    gain = k_v_s
    if base_height_m is not None:
        if not (math.isfinite(base_height_m) and base_height_m > 0
                and math.isfinite(gravity_m_s2) and gravity_m_s2 > 0):
            raise ValueError(f"base_height_m and gravity_m_s2 must be > 0, got {base_height_m}, {gravity_m_s2}")
        gain += math.sqrt(base_height_m / gravity_m_s2)
    xy = (base[:2] + _rotate_z(offset[..., :2], wz_cmd_rad_s * stance_s / 2.0)
          + v_cmd * stance_s / 2.0 + gain * (v - v_cmd))
    z = np.full(xy.shape[:-1] + (1,), float(ground_height_m))
    return np.concatenate([xy, z], axis=-1)
