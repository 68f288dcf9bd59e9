"""The gait's log of a walking run (every WBC tick, from the plant's truth) and its figures.

Per tick: the base's true position, yaw, world velocity and yaw rate, the schedule's stance,
MuJoCo's foot contacts (a foot touches when MuJoCo reports a contact force on it) and each
touching foot's slip speed at its contact point (sim_bridge.foot_contacts), the feet's
heights and the base reference's height.

`gait_figures` reduces it to what a walking user checks: the mean heading-frame velocity and
yaw rate over a window at the end (against the command), the stance feet's slip p99 over
every tick with a contact (no window left out), the base height's largest error against its
reference, and how often the measured contacts agree with the schedule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

COLUMNS = ("t", "x", "y", "z", "yaw", "vx", "vy", "vz", "wz", "z_ref",
           *(f"stance_{i}" for i in range(4)), *(f"contact_{i}" for i in range(4)),
           *(f"slip_{i}" for i in range(4)), *(f"foot_z_{i}" for i in range(4)))
_COL = {name: i for i, name in enumerate(COLUMNS)}


@dataclass
class GaitLog:
    """rows (n, len(COLUMNS)) in COLUMNS order (SI units: s, m, rad, m/s, rad/s)."""

    rows: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, _COL[name]]

    def block(self, prefix: str) -> np.ndarray:
        """(n, 4): the four feet's `prefix`_i columns (stance, contact, slip, foot_z)."""
        return self.rows[:, [_COL[f"{prefix}_{i}"] for i in range(4)]]


class GaitRecorder:
    """Collects GaitLog rows while a loop runs."""

    def __init__(self) -> None:
        self._rows: list[np.ndarray] = []

    def add(self, t: float, x_base: np.ndarray, yaw: float, z_ref: float, stance: np.ndarray, contact: np.ndarray,
            slip: np.ndarray, foot_z: np.ndarray) -> None:
        """One tick: x_base (12,) the true base state (rigid_body.base_vector), yaw (rad) its
        heading, z_ref (m) its height reference, stance / contact (4,) bool, slip (4,) m/s,
        foot_z (4,) m."""
        self._rows.append(np.concatenate([[t], x_base[0:3], [yaw], x_base[6:9], [x_base[11], z_ref],
                                          stance, contact, slip, foot_z]).astype(float))

    def log(self) -> GaitLog:
        return GaitLog(np.array(self._rows) if self._rows else np.zeros((0, len(COLUMNS))))


def gait_figures(log: GaitLog, command: tuple[float, float, float], window_s: float) -> dict:
    """Walking figures of a run: over the last window_s (s) the mean heading-frame velocity
    (vx, vy, m/s) and yaw rate (rad/s) against command (vx, vy, wz); over the whole run the p99
    slip (m/s) of feet in contact, the largest |base height - reference| (m), the fraction of
    ticks whose measured contacts equal the schedule's stance, and ticks with no contact."""
    if log.rows.shape[0] < 2:
        return {}
    t = log.column("t")
    last = t >= t[-1] - window_s
    span = float(t[last][-1] - t[last][0])
    # mean velocity over the window = displacement / time, in the heading frame of the mean yaw
    yaw = np.unwrap(log.column("yaw"))
    dx = float(log.column("x")[last][-1] - log.column("x")[last][0])
    dy = float(log.column("y")[last][-1] - log.column("y")[last][0])
    heading = float(np.mean(yaw[last]))
    c, s = math.cos(heading), math.sin(heading)
    vx = (c * dx + s * dy) / span if span > 0 else float("nan")
    vy = (-s * dx + c * dy) / span if span > 0 else float("nan")
    wz = float(yaw[last][-1] - yaw[last][0]) / span if span > 0 else float("nan")
    contact = log.block("contact") > 0.5
    stance = log.block("stance") > 0.5
    slip = log.block("slip")[contact]
    return {
        "gait_window_s": span,
        "base_vx_mean_m_s": vx, "base_vy_mean_m_s": vy, "base_wz_mean_rad_s": wz,
        "command_vx_m_s": float(command[0]), "command_vy_m_s": float(command[1]), "command_wz_rad_s": float(command[2]),
        "slip_p99_m_s": float(np.percentile(slip, 99)) if slip.size else 0.0,
        "slip_max_m_s": float(np.max(slip)) if slip.size else 0.0,
        "base_height_ref_error_max_m": float(np.max(np.abs(log.column("z") - log.column("z_ref")))),
        "contact_matches_schedule": float(np.mean(np.all(contact == stance, axis=1))),
        "ticks_without_contact": int(np.sum(~contact.any(axis=1))),
        "swing_apex_m": float(np.max(log.block("foot_z")[~stance])) if (~stance).any() else 0.0,
    }


def tracking_ok(figures: dict, tolerance: float = 0.15) -> dict[str, bool]:
    """Per commanded component (vx, vy, wz): mean within `tolerance` (relative) of a nonzero
    command, or within tolerance x the largest command's magnitude of a zero one."""
    cmd = np.array([figures["command_vx_m_s"], figures["command_vy_m_s"], figures["command_wz_rad_s"]])
    got = np.array([figures["base_vx_mean_m_s"], figures["base_vy_mean_m_s"], figures["base_wz_mean_rad_s"]])
    scale = max(float(np.max(np.abs(cmd))), 0.1)
    out = {}
    for name, c, g in zip(("vx", "vy", "wz"), cmd, got):
        out[name] = bool(abs(g - c) <= tolerance * (abs(c) if c != 0.0 else scale))
    return out
