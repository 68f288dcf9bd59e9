"""The B1 + Z1 start posture: the scene's home, standing on four feet."""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config, repo_configs_dir


def standing_configuration(joint_q: dict[str, float] | None = None) -> np.ndarray:
    """q (26,) Pinocchio convention of the scene's home posture (configs/scenes/b1_z1.toml
    [robot.home]; `joint_q` overrides joints by name, rad): the state the plant starts in and
    the OCP's rigid body is built at."""
    from robot_stack.models import robot

    model = robot("b1_z1")
    home = Config.load(repo_configs_dir() / "scenes" / "b1_z1.toml").table("robot").table("home")
    w, x, y, z = home.vector("base_quat_wxyz", length=4)
    joints = {n: home.table("joint_q").number(n) for n in model.names[2:]}
    unknown = set(joint_q or {}) - set(joints)
    if unknown:
        raise ValueError(f"joint_q names joints {sorted(unknown)} that the b1_z1 model does not have")
    joints.update({k: float(v) for k, v in (joint_q or {}).items()})
    return np.concatenate([home.vector("base_pos", length=3), [x, y, z, w], [joints[n] for n in model.names[2:]]])
