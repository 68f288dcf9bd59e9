"""Closed-loop harness for the whole-body controller: MuJoCo plant (ground truth state) + WBC at 400 Hz."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from robot_stack.config import Config
from robot_stack.wbc import WholeBodyController
from robot_stack.wbc.controller import default_config_path

WBC_RATE_HZ = 400.0


@dataclass
class Log:
    t: list = field(default_factory=list)
    q: list = field(default_factory=list)
    v: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    min_distance: list = field(default_factory=list)

    def arrays(self):
        return np.array(self.t), np.array(self.q), np.array(self.v), np.array(self.tau)


class ClosedLoop:
    """Plant (task b1_z1_stand) stepped at its 1 kHz, the WBC ticking at 400 Hz on the physics grid.

    The plant is advanced one physics step at a time so a push can be written into
    `xfrc_applied` before each step (the plant clears it every substep).
    """

    def __init__(self, controller: WholeBodyController, task: str = "b1_z1_stand") -> None:
        from sim_bridge.plant import Plant

        self.ctrl = controller
        self.plant = Plant(task)
        self.out = self.plant.step(0.0)
        self.q0 = self.out["ground_truth"]["q_pin"].copy()
        self.trunk = self.plant.model.body("trunk").id

    def run(self, duration: float, plan_fn, push=None, on_tick=None) -> Log:
        """plan_fn(t, q0) -> WholeBodyPlan | None; on_tick(t, q, v, tau, ctrl) after each WBC tick;
        push = (t_start, t_end, force_world (3,) N) on the trunk CoM."""
        plant, ctrl, log = self.plant, self.ctrl, Log()
        t_start = plant.time
        next_tick = t_start
        tau = np.zeros(len(plant.input_names))
        while plant.time < t_start + duration - 1e-12:
            t = plant.time
            gt = self.out["ground_truth"]
            if t >= next_tick - 1e-9:
                q, v = gt["q_pin"], gt["v_pin"]
                tau = ctrl.step(t, q, v, plan_fn(t, self.q0))
                if on_tick is not None:
                    on_tick(t, q, v, tau, ctrl)
                log.t.append(t)
                log.q.append(q.copy())
                log.v.append(v.copy())
                log.tau.append(tau.copy())
                log.mode.append(ctrl.status.mode)
                log.min_distance.append(ctrl.status.min_collision_distance)
                next_tick += 1.0 / WBC_RATE_HZ
            if push is not None and push[0] <= t < push[1]:
                plant.data.xfrc_applied[self.trunk, 0:3] = push[2]
            self.out = plant.step(t + plant.dt, {"tau": tau})
        return log


@pytest.fixture(scope="session")
def wbc_config() -> Config:
    return Config.load(default_config_path())


@pytest.fixture
def make_controller(wbc_config):
    def make(*overrides: str) -> WholeBodyController:
        cfg = wbc_config.with_overrides(list(overrides)) if overrides else wbc_config
        return WholeBodyController(cfg)
    return make


@pytest.fixture
def closed_loop():
    return ClosedLoop


@pytest.fixture(scope="session")
def home_q() -> np.ndarray:
    """The scene's standing keyframe as a Pinocchio q (nq,)."""
    import pinocchio as pin

    from robot_stack.config import repo_configs_dir
    from robot_stack.models.robots import robot
    from robot_stack.models.state_conversion import quat_wxyz_to_xyzw

    model = robot("b1_z1")
    home = Config.load(repo_configs_dir() / "scenes" / "b1_z1.toml").table("robot").table("home")
    q = pin.neutral(model)
    q[0:3] = home.vector("base_pos", length=3)
    q[3:7] = quat_wxyz_to_xyzw(np.array(home.vector("base_quat_wxyz", length=4)))
    jq = home.table("joint_q")
    for name in model.names[2:]:
        q[model.joints[model.getJointId(name)].idx_q] = jq.number(name)
    return q
