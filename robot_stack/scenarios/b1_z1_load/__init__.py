"""Scenario b1_z1_load (paper Sec. IV-A): B1 + Z1 standing, carrying a 1 kg load under a disturbance.

    robot-stack run b1_z1_load --controller multitask --task load_sin_w2 --json
    robot-stack collect b1_z1_load           # training data under the nominal MPC

The load is a point mass on the B1 + Z1 manipulation core (load_object.py); the paper's
Table III tasks (sin + exp disturbance) are in sin_exp.py. Numbers: configs/scenarios/b1_z1_load.toml.
"""

from __future__ import annotations

from robot_stack.scenarios.b1_z1.scenario import ManipulationScenario
from robot_stack.scenarios.b1_z1_load.load_object import LoadObject
from robot_stack.scenarios.b1_z1_load.load_settings import LoadScenarioSettings

SCENARIO = ManipulationScenario(LoadObject, LoadScenarioSettings)
