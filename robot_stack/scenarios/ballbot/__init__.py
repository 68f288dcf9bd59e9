"""Scenario `ballbot` (paper Sec. III-1, IV-B): the 8-DoF ballbot with a 3-DoF arm under a
full-dynamics adaptive MPC.

    robot-stack run ballbot --controller multitask --json
    robot-stack collect ballbot

Parts: ocp.py (the OCP), closed_loop.py (lockstep loop, error samples), feedback_node.py (the
400 Hz feedback), nodes.py (the process set's nodes), trajectories.py (end-effector targets),
collection.py (training data), training.py (models trained on demand), controllers.py,
prediction_guard.py, scenario.py (`SCENARIO`, the scenario protocol). Numbers:
configs/scenarios/ballbot.toml.
"""

from __future__ import annotations

from robot_stack.scenarios.ballbot.scenario import SCENARIO

__all__ = ["SCENARIO"]
