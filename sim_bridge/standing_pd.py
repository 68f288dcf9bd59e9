"""The joint PD that holds B1 + Z1 in its `home` posture (gains in the scene config's [standing_pd])."""

from __future__ import annotations

from typing import Callable

import numpy as np


def standing_pd_gains(plant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_home, kp, kd) per joint of `plant.joint_names` [rad, N m/rad, N m s/rad]."""
    pd = plant.scene_config.table("standing_pd")
    home = plant.scene_config.table("robot").table("home").table("joint_q")
    q_home = np.array([home.number(n) for n in plant.joint_names])
    legs = np.array([n[:2] in ("FL", "FR", "RL", "RR") for n in plant.joint_names])
    kp = np.where(legs, pd.number("kp_leg"), pd.number("kp_arm"))
    kd = np.where(legs, pd.number("kd_leg"), pd.number("kd_arm"))
    return q_home, kp, kd


def standing_pd(plant, feedforward: np.ndarray | None = None) -> Callable[[dict], np.ndarray]:
    """sensors -> tau: kp (q_home - joint_q) - kd joint_v (+ a constant feedforward torque)."""
    q_home, kp, kd = standing_pd_gains(plant)
    ff = np.zeros(q_home.size) if feedforward is None else np.asarray(feedforward, dtype=float)
    return lambda s: ff + kp * (q_home - s["joint_q"]) - kd * s["joint_v"]
