"""Fallback control: hold a joint posture with PD + damping (no QP, no plan).

tau = kp (q_hold - q_j) - kd v_j (+ a feedforward, e.g. the arm's gravity torques), clipped to the torque limits (N m); used when the QP
fails or the plan is stale or invalid. The held posture is the last one the QP
controlled successfully (or the current one if there was none).
"""

from __future__ import annotations

import numpy as np


class PostureHold:
    """Joint PD holding `q_hold` (joint positions, rad)."""

    def __init__(self, kp: np.ndarray, kd: np.ndarray, tau_max: np.ndarray) -> None:
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.tau_max = np.asarray(tau_max, dtype=float)
        if not (self.kp.shape == self.kd.shape == self.tau_max.shape):
            raise ValueError("kp, kd and tau_max must have one entry per joint")
        self.q_hold = np.zeros_like(self.kp)

    def hold(self, q_joints: np.ndarray) -> None:
        """Set the posture to hold (rad)."""
        self.q_hold[:] = q_joints

    def torques(self, q_joints: np.ndarray, v_joints: np.ndarray, tau_ff: np.ndarray | None = None) -> np.ndarray:
        """PD torques (N m) toward q_hold plus a feedforward tau_ff, clipped to +-tau_max."""
        tau = self.kp * (self.q_hold - q_joints) - self.kd * v_joints
        if tau_ff is not None:
            tau = tau + tau_ff
        return np.clip(tau, -self.tau_max, self.tau_max)
