"""Scenario `ballbot` (issue 7): the 8-DoF ballbot with a 3-DoF arm under a full-dynamics
adaptive MPC (paper Sec. III-1, IV-B).

Scenario-module protocol (robot_stack/scenarios/__init__.py): CONTROLLERS, DEFAULT_TASK,
run(RunOptions) -> summary, collect(CollectOptions) -> files. Heavy imports stay inside
run / collect. Parts: ocp.py (the OCP), feedback_node.py (400 Hz node), closed_loop.py
(lockstep loop, error samples), trajectories.py (end-effector targets), training.py
(models on demand), scenario.py (run / collect). Numbers: configs/scenarios/ballbot.toml.
"""

from __future__ import annotations

CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask")
DEFAULT_TASK = "ballbot_perturbed"


def run(options) -> dict:
    """One closed-loop run; see scenario.run."""
    from robot_stack.scenarios.ballbot import scenario

    return scenario.run(options)


def collect(options) -> list[str]:
    """The training task data; see scenario.collect."""
    from robot_stack.scenarios.ballbot import scenario

    return scenario.collect(options)
