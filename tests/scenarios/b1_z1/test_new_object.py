"""The object interface is real: a third object, written here with nothing but its own model and
config, runs on the B1 + Z1 manipulation core in lockstep for 2 s.

The object is a spring-loaded lever: the door_spring task's hinged panel (a torsion spring
pulls it shut), modelled by the controller as a lever WITH its spring (the door scenario's
model has none), held at a set angle against the spring. Its settings are its own dataclass
and TOML file; nothing of robot_stack.scenarios.b1_z1_door is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from robot_stack.config import Config, repo_configs_dir, setting
from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel
from robot_stack.models import robot
from robot_stack.models.object_models import DoorHinge
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1.object_model import EndEffectorTarget, ManipulatedObject
from robot_stack.scenarios.b1_z1.rigid_body import BASE_STATES, FORCE_INPUTS, apply_horizon, base_dynamics
from robot_stack.scenarios.b1_z1.settings import B1Z1ScenarioSettings

LEVER_TOML = """
default_task = "door_spring"
training_tasks = ["door_spring"]
duration_s = 2.0
models_dir = "out/models/spring_lever"
tasks_dir = "out/tasks/spring_lever"
plots_dir = "out/plots/spring_lever"

[lever]
inertia_kg_m2 = 2.81808        # the panel and handle about the hinge
stiffness_n_m_rad = 20.0       # the spring the task puts on the hinge
hinge_offset_m = [0.06, 0.75, 0.0]   # hinge - handle at angle 0 (z: the hinge line is vertical, at z = 0)
arm_home = { joint2 = 1.2, joint3 = -1.2 }
hold_angle_rad = 0.15

[model]
gravity_m_s2 = 9.81

[ocp]
name = "test_spring_lever"
N = 10
T_s = 1.0

[cost]
q_base = 200.0
q_base_vel = 10.0
q_angle = 2000.0
q_rate = 20.0
r_force = 1.0e-4

[closed_loop]
mpc_rate_hz = 70.0
wbc_rate_hz = 400.0
state_source = "ground_truth"
fall_height_tolerance_m = 0.05
settle_s = 0.1

[collect]
duration_s = 2.0

[wbc]
overrides = ["tasks.arm.weight=0.05", "tasks.end_effector.kp=0.0", "tasks.end_effector.kd=0.0"]

[adaptation]
sigma_q = 1.0e-4
sigma_r = 1.0

[training]
n_frequencies = 3
singletask_task = "door_spring"
nn_features = 9
nn_iter = 10

[solver]
qp_solver = "hpipm"

[solver.hpipm]
iter_max = 50

[solver.codegen]
codegen = true
flags = ["-O1"]
"""


@dataclass(frozen=True, kw_only=True)
class LeverTable:
    inertia_kg_m2: float = setting(positive=True)
    stiffness_n_m_rad: float = setting(min=0.0)
    hinge_offset_m: tuple[float, ...] = setting(length=3)
    arm_home: dict[str, float] = setting(default_factory=dict)
    hold_angle_rad: float


@dataclass(frozen=True, kw_only=True)
class LeverCost:
    q_base: float = setting(positive=True)
    q_base_vel: float = setting(positive=True)
    q_angle: float = setting(positive=True)
    q_rate: float = setting(positive=True)
    r_force: float = setting(positive=True)


@dataclass(frozen=True, kw_only=True)
class LeverSettings(B1Z1ScenarioSettings):
    SCENARIO = "spring_lever"
    lever: LeverTable
    cost: LeverCost


class SpringLever(ManipulatedObject):
    """A lever on a vertical hinge with a torsion spring, held at hold_angle_rad by the gripper."""

    name = "spring_lever"
    input_names = ["lever_angle", "lever_rate"]
    output_names = ["lever_acc"]
    n_object_q = 1

    def __init__(self, settings: LeverSettings, phase: str = "run", q0: np.ndarray | None = None) -> None:
        super().__init__(settings, phase)
        q0 = self.start_configuration() if q0 is None else q0
        model = robot("b1_z1")
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        h0 = data.oMf[model.getFrameId("tool_point")].translation.copy()
        lv = settings.lever
        hinge = h0 + np.array(lv.hinge_offset_m)
        hinge[2] = 0.0
        self.hinge = DoorHinge(lv.inertia_kg_m2, hinge, [0.0, 0.0, -1.0], h0, stiffness=lv.stiffness_n_m_rad)
        a, ad, add = ca.SX.sym("a"), ca.SX.sym("ad"), ca.SX.sym("add")
        self.kinematics = ca.Function("k", [a, ad, add], [self.hinge.handle_position(a),
                                                          self.hinge.handle_velocity(a, ad),
                                                          self.hinge.handle_acceleration(a, ad, add)])
        self.dynamics = self.hinge.function("dynamics")

    def arm_home(self) -> dict[str, float]:
        return dict(self.settings.lever.arm_home)

    def acceleration_filter(self) -> ConstantAccelerationFilter:
        est = Config.load(repo_configs_dir() / "estimation" / "door_acceleration.toml")
        return ConstantAccelerationFilter.from_config(est.table("filter"))

    def measurement(self, input_names: list[str]) -> ErrorMeasurement:
        return ErrorMeasurement(self.dynamics, input_names=list(input_names), output_names=self.output_names,
                                locations=lambda x, u: np.asarray(x, float)[0:2], output_rows=(1,))

    def acceleration_of_interest(self, a_hat: np.ndarray) -> list[float]:
        return [float(a_hat[0])]

    def rest_input(self) -> np.ndarray:
        return np.zeros(3)

    def build_ocp(self, body, error_model: ErrorModel, q0: np.ndarray) -> Ocp:
        s = self.settings
        ocp = Ocp(s.ocp.name, BASE_STATES + ["angle", "rate"], list(FORCE_INPUTS))
        x, u = ocp.x, ocp.u
        feet = ocp.parameter("feet", 12, np.zeros(12))
        com_offset = ocp.parameter("com_offset", 3, np.zeros(3))
        x_ref = ocp.parameter("x_ref", 14, np.zeros(14))
        base = base_dynamics(x, u, self.hinge.handle_position(x[12]), feet, com_offset, body,
                             s.model.gravity_m_s2)
        ocp.set_dynamics(ca.vertcat(base, self.hinge.dynamics(x[12:14], u[12:15])))
        ocp.add_error_model(error_model, target_states=["rate"], z_names=["angle", "rate"], parameter="K")
        c = s.cost
        w_x = np.concatenate([np.full(6, c.q_base), np.full(6, c.q_base_vel), [c.q_angle, c.q_rate]])
        u_static = np.zeros(15)
        u_static[2:12:3] = body.mass * s.model.gravity_m_s2 / 4.0
        ocp.set_stage_cost(ca.vertcat(x - x_ref, u - u_static), ca.vertcat(ca.DM(w_x), ca.DM(np.full(15, c.r_force))))
        ocp.set_terminal_cost(x - x_ref, ca.DM(w_x))
        for i in range(4):
            fx, fy, fz = u[3 * i], u[3 * i + 1], u[3 * i + 2]
            ocp.add_constraint(ca.vertcat(0.5 * fz - fx, 0.5 * fz + fx, 0.5 * fz - fy, 0.5 * fz + fy), 0.0, np.inf,
                               soft=True, l1=100.0, l2=1000.0, name=f"cone_{i}")
        ocp.bound_inputs(["fee_x", "fee_y", "fee_z"], [-60.0] * 3, [60.0] * 3)
        apply_horizon(ocp, s.ocp)
        return ocp

    def mpc_state(self, x_base, object_q, object_v) -> np.ndarray:
        return np.concatenate([x_base, [float(object_q[0]), float(object_v[0])]])

    def set_origin(self, object_q) -> None:
        pass

    def reference(self, t_stages: np.ndarray) -> np.ndarray:
        ramp = np.clip(t_stages / 1.0, 0.0, 1.0) * self.settings.lever.hold_angle_rad
        return np.stack([ramp, np.zeros_like(ramp)], axis=1)

    def start_object_state(self, q0):
        return np.zeros(1), np.zeros(1)

    def grasp_point(self, object_q_true) -> np.ndarray:
        return np.asarray(self.kinematics(float(object_q_true[0]), 0.0, 0.0)[0]).reshape(3)

    def end_effector_target(self, x, u, error_model, k) -> EndEffectorTarget:
        f = u[12:15]
        acc = float(np.asarray(self.dynamics(x[12:14], f, 0.0)).reshape(-1)[1])
        p, v, a = (np.asarray(o).reshape(3) for o in self.kinematics(x[12], x[13], acc))
        return EndEffectorTarget(p, v, a, f)

    def arm_reference(self, q, v, arm_q0):
        return q[19:25].copy(), v[18:24].copy()

    def ground_truth_model(self, task, task_overrides=None):
        comp = ComponentModel(ConstantFeatures(2), prior_var=[1.0], noise_var=[1.0])
        return ErrorModel([comp], input_names=self.input_names, output_names=self.output_names,
                          method="ground_truth"), np.zeros(1)

    def summarise(self, log) -> dict:
        e = log.object_ref[:, 0] - log.object_q_true[:, 0]
        return {"tracking_rmse": float(np.sqrt(np.mean(e ** 2))), "final_angle_rad": float(log.object_q_true[-1, 0])}

    def plot_tracking(self, ax, log) -> str:
        ax.plot(log.t_s, log.object_q_true[:, 0])
        return "lever_angle"


@pytest.fixture(scope="module")
def lever_settings(tmp_path_factory) -> LeverSettings:
    path = tmp_path_factory.mktemp("lever") / "spring_lever.toml"
    path.write_text(LEVER_TOML)
    return LeverSettings.load([], path)[0]


def test_a_spring_loaded_lever_is_held_against_its_spring_on_the_core(lever_settings):
    nominal = Controller("nominal", *nominal_model(SpringLever.input_names, SpringLever.output_names), adapt=False)
    log = ManipulationLoop(lever_settings, SpringLever, "door_spring", nominal).run(2.0)
    assert log.t_s.size == pytest.approx(2.0 * 70, abs=2) and all(s == "ok" for s in log.statuses)
    assert not log.fell and np.max(np.abs(log.base_height_m - log.base_height0_m)) < 0.03
    # the spring pulls it shut (rest angle 0); the robot holds it open near the set angle
    angle = log.object_q_true[:, 0]
    hold = lever_settings.lever.hold_angle_rad
    assert angle[-1] == pytest.approx(hold, abs=0.05)
    assert np.all(log.grasp_error_m < 0.05)   # the gripper stays on the handle
    # the pull's torque about the hinge holds the spring's k * alpha (within the hinge's own
    # Coulomb friction of the door tasks, 1.5 N m)
    lever = SpringLever(lever_settings)
    late = log.t_s > 1.5
    torque = []
    for alpha, f in zip(angle[late], log.f_ee_applied_n[late]):
        r = np.asarray(lever.kinematics(alpha, 0.0, 0.0)[0]).reshape(3) - lever.hinge.hinge_position
        torque.append(float(lever.hinge.hinge_axis @ np.cross(r, f)))
    spring = lever_settings.lever.stiffness_n_m_rad * angle[late]
    assert np.median(np.asarray(torque) - spring) == pytest.approx(0.0, abs=1.6)

def test_its_settings_are_checked_like_any_scenario_config(tmp_path):
    from robot_stack.config import ConfigError

    path = tmp_path / "spring_lever.toml"
    path.write_text(LEVER_TOML.replace("hold_angle_rad", "hold_angel_rad"))
    with pytest.raises(ConfigError, match="hold_angel_rad.*did you mean 'lever.hold_angle_rad'"):
        LeverSettings.load([], path)
