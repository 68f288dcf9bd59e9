"""The door closed loop as runtime nodes (configs/launch/b1_z1_door.toml): b1_z1_load's
nodes with the door's pieces from closed_loop.py (`DoorObject`, `DoorPlanner`,
`door_whole_body_plan`, `start_configuration`) and its controllers (controllers.py):

    plant --sensors--> estimator --estimate--> mpc --plan--> wbc --tau--> plant

- `DoorPlantNode`: b1_z1_load's plant node with the door scenario's arm posture
  ([plant].arm_home of configs/scenarios/b1_z1_door.toml, so the scene puts the handle at
  the stretched arm's tool point). Params: `task`, `seed`, `overrides` (scenario --set).
- `DoorEstimatorNode`: alpha_ddot from the ConstantAccelerationFilter on the measured
  (alpha, alpha_dot), the error sample y = alpha_ddot_hat - f_n(x_o, f_ee) at z = (alpha, alpha_dot).
- `DoorMpcNode`: Kalman adaptation of K, one RTI step of the door OCP towards the angle
  reference; scalars alpha, alpha_dot, alpha_des, alpha_dot_des (rad, rad/s) besides the
  load node's (f_ee, y, e(z; K), RTI time, QP iterations, K).
- `DoorWbcNode`: the plan at the tick time with the handle as the end-effector task and the
  measured arm joints as the arm reference (as in the lockstep loop).

Fallbacks are the load nodes' (b1_z1_load/nodes.py).
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config
from robot_stack.scenarios.b1_z1_door import closed_loop as dcl
from robot_stack.scenarios.b1_z1_door.controllers import INPUT_NAMES, controller_model
from robot_stack.scenarios.b1_z1_load.nodes import B1Z1EstimatorNode, LoadMpcNode, LoadWbcNode
from sim_bridge.b1_z1_plant_node import B1Z1PlantNode


class DoorPlantNode(B1Z1PlantNode):
    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        cfg = dcl.scenario_config(params.get("overrides", [], type=list))
        d = params.to_dict()
        d.pop("overrides", None)
        d["task"] = params.string("task", cfg.string("default_task"))
        d["task_overrides"] = dcl.plant_overrides(cfg)
        super().__init__(Config.from_dict(d), rng, rate_hz)


class DoorEstimatorNode(B1Z1EstimatorNode):
    OBJECT = dcl.DoorObject
    SCENARIO_CONFIG = staticmethod(dcl.scenario_config)
    Z_NAMES = INPUT_NAMES


class DoorMpcNode(LoadMpcNode):
    PLANNER = dcl.DoorPlanner
    SCENARIO_CONFIG = staticmethod(dcl.scenario_config)
    CONTROLLER_MODEL = staticmethod(controller_model)
    OBJECT_SCALARS = ["alpha", "alpha_dot", "alpha_des", "alpha_dot_des"]
    start_configuration = staticmethod(dcl.start_configuration)

    def object_scalars(self, s: dict[str, float], obj_q: np.ndarray, obj_v: np.ndarray, ref: np.ndarray) -> None:
        """The door's measured angle and rate and their references now (rad, rad/s)."""
        s["alpha"], s["alpha_dot"] = float(obj_q[0]), float(obj_v[0])
        s["alpha_des"], s["alpha_dot_des"] = float(ref[0, 12]), float(ref[0, 13])


class DoorWbcNode(LoadWbcNode):
    OBJECT = dcl.DoorObject
    WBC_PLAN = staticmethod(dcl.door_whole_body_plan)
    SCENARIO_CONFIG = staticmethod(dcl.scenario_config)
    CONTROLLER_MODEL = staticmethod(controller_model)
    start_configuration = staticmethod(dcl.start_configuration)

    def arm_reference(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured arm joints (the end-effector task places the arm on the handle)."""
        return q[dcl.ARM_Q].copy(), v[dcl.ARM_V].copy()
