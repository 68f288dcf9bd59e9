"""The ballbot's plant and MPC nodes with display frames for the recording's 3D scene.

The runner asks for a frame at the recording's display rate (the MPC at every tick) after
the tick's outputs are out (robot_stack.runtime.node_runner); `BallbotScene`
(scene_recording.py) logs them in the recorder's process. `display` only reads state.

Frame fields: plant `qpos` (MuJoCo's qpos at t); mpc `plan_x` (N+1, 16) knots of the
Pinocchio state (q, v) from `plan_t0` every `plan_dt` s.
"""

from __future__ import annotations

import numpy as np

from robot_stack.scenarios.ballbot.nodes import BallbotMpcNode
from sim_bridge.ballbot_plant_node import BallbotPlantNode


class DisplayedBallbotPlantNode(BallbotPlantNode):
    """BallbotPlantNode with the scene's state as display frames (its step leaves the physics at t)."""

    RECORDING_SCENE = "robot_stack.scenarios.ballbot.scene_recording:BallbotScene"

    def display(self, t: float) -> dict[str, np.ndarray]:
        return {"qpos": self.plant.data.qpos}


class DisplayedBallbotMpcNode(BallbotMpcNode):
    """BallbotMpcNode with each tick's plan as a display frame."""

    DISPLAY_EVERY_TICK = True

    def step(self, t, inputs):
        out = super().step(t, inputs)
        self._shown = out.get("plan")
        return out

    def display(self, t: float) -> dict[str, np.ndarray]:
        plan = getattr(self, "_shown", None)
        return {} if plan is None else {"plan_x": plan["x"], "plan_t0": plan["t0"], "plan_dt": plan["dt"]}
