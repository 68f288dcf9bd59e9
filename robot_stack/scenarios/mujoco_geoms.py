"""MuJoCo geoms as Rerun primitives, for the scene loggers of recordings (scene_recording.py
of a scenario): a geom's pose in its body and its shape (box, sphere, ellipsoid, cylinder,
capsule; planes and meshes are left out)."""

from __future__ import annotations

import mujoco
import numpy as np


def rgba8(rgba) -> list[int]:
    """RGBA in [0, 1] as 8-bit values."""
    return [round(255 * min(max(c, 0.0), 1.0)) for c in rgba]


def xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) quaternions as Rerun's (x, y, z, w), along the last axis."""
    return np.asarray(wxyz)[..., [1, 2, 3, 0]]


def log_geom(rec, path: str, model: mujoco.MjModel, g: int, rgba: list[int] | None = None) -> bool:
    """Log geom `g` statically at `path` (its pose in its body, its shape in its colour or
    `rgba`); False if its type has no primitive here."""
    import rerun as rr

    size, kind = model.geom_size[g], model.geom_type[g]
    colors = [rgba or rgba8(model.geom_rgba[g])]
    T = mujoco.mjtGeom
    if kind == T.mjGEOM_BOX:
        shape = rr.Boxes3D(half_sizes=[size], colors=colors, fill_mode="solid")
    elif kind == T.mjGEOM_SPHERE:
        shape = rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=colors, fill_mode="solid")
    elif kind == T.mjGEOM_ELLIPSOID:
        shape = rr.Ellipsoids3D(half_sizes=[size], colors=colors, fill_mode="solid")
    elif kind == T.mjGEOM_CYLINDER:
        shape = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=colors, fill_mode="solid")
    elif kind == T.mjGEOM_CAPSULE:
        shape = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], colors=colors)
    else:
        return False
    rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=xyzw(model.geom_quat[g])), static=True)
    rec.log(path, shape, static=True)
    return True
