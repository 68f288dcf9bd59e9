"""robot_stack.locomotion: gaits, contact schedules, swing trajectories and footholds.

Robot-agnostic (feet are names from the gait's config) and free of MPC / WBC code:
- `GaitSettings`, `read_gait_settings`, `load_gait_settings`: the `[gait]` table, checked.
- `ContactSchedule`: stance / swing, phases and next events at any time, per MPC stage,
  with start / stop commands.
- `SwingTrajectory`: a swing foot's position, velocity and acceleration.
- `raibert_foothold`: where a swing foot lands.
"""

from robot_stack.locomotion.contact_schedule import ContactSchedule, ContactState
from robot_stack.locomotion.footholds import command_velocity_world, raibert_foothold
from robot_stack.locomotion.gait_settings import (FootholdSettings, GaitSettings, base_velocity_problem, check_gait,
                                                  gait_problem, load_gait_settings, read_gait_settings)
from robot_stack.locomotion.swing_trajectory import SwingTrajectory

__all__ = ["ContactSchedule", "ContactState", "FootholdSettings", "GaitSettings", "SwingTrajectory",
           "base_velocity_problem", "check_gait", "command_velocity_world", "gait_problem", "load_gait_settings",
           "raibert_foothold", "read_gait_settings"]
