"""The MPC's error model per controller for the door: nominal, ground truth, and the learned ones.

Every controller is (ErrorModel, K0, adapt): e(z; K) on the door's angular acceleration
(rad/s^2) at z = (alpha [rad], alpha_dot [rad/s]), its initial coefficients and whether
the Kalman adapter updates K online.

- nominal: e = 0 (a constant feature with K = 0), no adaptation.
- ground_truth: the task's passive hinge torques over the nominal inertia,
  e = (-k alpha - d alpha_dot - tau_c tanh(alpha_dot / v_c)) / I, with the features
  `DoorPassiveFeatures` and K = -(k, d, tau_c) / I (stiffness, damping and the box's
  Coulomb torque of the task's scene); the human pushes (time, not state) and the box's
  extra inertia are not representable and stay out. No adaptation.
- offset, singletask, multitask, nn: trained with robot_stack.learning on task data
  collected under the nominal controller (b1_z1_load's `trained_model`), adapted online.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from robot_stack.config import Config
from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel
from robot_stack.learning.feature_map import ArrayOps, FeatureMap
from robot_stack.scenarios.b1_z1_load.controllers import trained_model

CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask", "nn")
LEARNED = ("offset", "singletask", "multitask", "nn")
INPUT_NAMES = ["door_angle", "door_rate"]
OUTPUT_NAMES = ["door_acc"]


def check_controller(name: str) -> str:
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r} for b1_z1_door; choose one of {', '.join(CONTROLLERS)}")
    return name


class DoorPassiveFeatures(FeatureMap):
    """phi(alpha, alpha_dot) = [alpha, alpha_dot, tanh(alpha_dot / v_c)] (rad, rad/s, 1)."""

    kind = "door_passive"

    def __init__(self, smoothing_velocity: float) -> None:
        super().__init__(2)
        v_c = float(smoothing_velocity)
        if not np.isfinite(v_c) or v_c <= 0.0:
            raise ValueError(f"smoothing_velocity must be finite and > 0 (rad/s), got {smoothing_velocity}")
        self.smoothing_velocity = v_c

    @property
    def n_features(self) -> int:
        return 3

    def get_params(self) -> np.ndarray:
        return np.zeros(0)

    def with_params(self, theta: np.ndarray) -> "DoorPassiveFeatures":
        if np.asarray(theta).size != 0:
            raise ValueError("DoorPassiveFeatures has no trainable parameters")
        return DoorPassiveFeatures(self.smoothing_velocity)

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        pick_alpha = np.array([[1.0], [0.0]])
        pick_rate = np.array([[0.0], [1.0]])
        rate = ops.matmul(z, pick_rate)
        return ops.hcat([ops.matmul(z, pick_alpha), rate, ops.tanh(ops.matmul(z, pick_rate / self.smoothing_velocity))])

    def to_dict(self) -> dict:
        return {"kind": self.kind, "input_dim": 2, "smoothing_velocity": self.smoothing_velocity}


def nominal_model() -> tuple[ErrorModel, np.ndarray]:
    comp = ComponentModel(ConstantFeatures(2), prior_var=[1.0], noise_var=[1.0])
    return ErrorModel([comp], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, method="nominal"), np.zeros(1)


def task_passive_coefficients(task_name: str) -> tuple[float, float, float]:
    """(stiffness N m/rad, damping N m s/rad, Coulomb torque N m) of the task's door hinge."""
    from sim_bridge.scenes import door_friction_torque
    from sim_bridge.tasks import load_task

    scene = load_task(task_name).scene_config()
    if scene.string("scene") != "b1_z1_door":
        raise ValueError(f"task {task_name!r} is not a door task (scene {scene.string('scene')!r})")
    door = scene.table("door")
    g = -scene.table("physics").vector("gravity", length=3)[2]
    return door.number("stiffness", min=0.0), door.number("damping", min=0.0), door_friction_torque(door, g)


def ground_truth_model(task_name: str, cfg: Config) -> tuple[ErrorModel, np.ndarray]:
    """The task's passive torques as an error model with exact K (see the module docstring)."""
    k, d, tau_c = task_passive_coefficients(task_name)
    inertia = cfg.table("door").positive("inertia_kg_m2")
    v_c = cfg.table("ground_truth").positive("coulomb_smoothing_rad_s")
    comp = ComponentModel(DoorPassiveFeatures(v_c), prior_var=[1.0] * 3, noise_var=[1.0])
    model = ErrorModel([comp], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, method="ground_truth")
    return model, -np.array([k, d, tau_c]) / inertia


def controller_model(name: str, cfg: Config, task: str, root: Path, collect, say,
                     seed: int = 0) -> tuple[ErrorModel, np.ndarray, bool]:
    """(model, K0, adapt) for controller `name` on `task` (learned ones trained on first use)."""
    check_controller(name)
    if name == "nominal":
        return (*nominal_model(), False)
    if name == "ground_truth":
        return (*ground_truth_model(task, cfg), False)
    model = trained_model(name, cfg, root, collect, say, seed)
    return model, model.stacked_prior_mean(), True
