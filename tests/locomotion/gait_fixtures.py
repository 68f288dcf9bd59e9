"""Gait settings for the locomotion tests, built from tables as a config file would give them."""

from __future__ import annotations

from robot_stack.config import Config
from robot_stack.locomotion import GaitSettings, read_gait_settings

FEET = ("FR_foot", "FL_foot", "RR_foot", "RL_foot")
MPC_STAGE_S = 1.0 / 15.0          # the B1 + Z1 scenarios' OCP: 1 s in 15 intervals


def trot_table(**changes) -> dict:
    """A `[gait]` table of a trot: period 0.5 s, duty 0.6 (swing 0.2 s), FL + RR lift off at
    phase 0, FR + RL at 1/2; `changes` replace keys (None removes one)."""
    table = {"name": "trot", "feet": list(FEET), "period_s": 0.5, "duty_factor": 0.6, "swing_height_m": 0.08,
             "phase_offsets": [0.5, 0.0, 0.0, 0.5], "transition_s": 0.0, "max_vx_m_s": 0.5, "max_vy_m_s": 0.2,
             "max_wz_rad_s": 0.5, "foothold": {"k_v_s": 0.03, "capture_point": False}}
    table.update(changes)
    return {k: v for k, v in table.items() if v is not None}


def trot(**changes) -> GaitSettings:
    return read_gait_settings(Config({"gait": trot_table(**changes)}, "test.toml").table("gait"),
                              mpc_stage_s=MPC_STAGE_S)
