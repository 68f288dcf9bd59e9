"""Scenario b1_z1_door (paper Sec. IV-C): B1 + Z1 standing, pulling a door open.

    robot-stack run b1_z1_door --controller multitask --task door_friction_2p5kg --json
    robot-stack collect b1_z1_door           # training data under the nominal MPC
    robot-stack demo                         # the multi-task MPC as four processes in real time

The door is a hinged panel on the B1 + Z1 manipulation core (door_object.py); demo.py is the
`robot-stack demo` run. Numbers: configs/scenarios/b1_z1_door.toml.
"""

from __future__ import annotations

from robot_stack.scenarios.b1_z1.scenario import ManipulationScenario
from robot_stack.scenarios.b1_z1_door.door_object import DoorObject
from robot_stack.scenarios.b1_z1_door.door_settings import DoorScenarioSettings

SCENARIO = ManipulationScenario(DoorObject, DoorScenarioSettings)
