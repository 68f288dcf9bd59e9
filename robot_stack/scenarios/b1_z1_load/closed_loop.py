"""The lockstep closed loop: plant 1 kHz, MPC (RTI) 70 Hz, whole-body QP 400 Hz, in one process.

Per physics tick (1 ms): the plant advances; the load's acceleration filter takes the
measured load position and velocity. On an MPC tick: the error sample y = a_hat - f_n
(f_n with the f_ee the plan applies now) goes to the Kalman adapter, its K to the MPC
(`set_parameter("K")`), then one RTI step from the measured state. On a WBC tick: the
plan interpolated at t becomes a WholeBodyPlan and the QP gives the torques.
Robot state: the plant's ground truth (`state_source = "ground_truth"`) or the
FloatingBaseEstimator on the noisy IMU/encoders (`"estimator"`); the load state is
always the noisy `object_q`, `object_v` sensors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.kalman_adapter import KalmanAdapter
from robot_stack.models import robot
from robot_stack.models.object_models import PointMassLoad
from robot_stack.mpc import RTISolver, SolverOptions
from robot_stack.scenarios.b1_z1_load import joint_limits as jl
from robot_stack.scenarios.b1_z1_load import mpc_model as mm
from robot_stack.wbc import WholeBodyController, WholeBodyPlan
from robot_stack.wbc.plan import FOOT_NAMES


def scenario_config(overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """configs/scenarios/b1_z1_load.toml with `--set` overrides."""
    return Config.load(repo_configs_dir() / "scenarios" / "b1_z1_load.toml").with_overrides(list(overrides))


def rigid_body(model: pin.Model, q: np.ndarray) -> tuple[mm.RigidBody, np.ndarray]:
    """Mass, composite inertia about the CoM (world axes) and CoM - base origin (world), at q."""
    data = model.createData()
    pin.ccrba(model, data, q, np.zeros(model.nv))
    com = pin.centerOfMass(model, data, q)
    return mm.RigidBody(float(data.Ig.mass), np.array(data.Ig.inertia)), com - q[0:3]


def height_reference(cfg: Config, t: np.ndarray, key: str = "height_reference") -> np.ndarray:
    """Piecewise-constant load offset (m) from its initial position, [closed_loop].<key> rows
    [start time s, offset m]: height_reference (world z) or lateral_reference (world y)."""
    rows = cfg.table("closed_loop").get(key, type=list)
    if not rows or any(not isinstance(r, list) or len(r) != 2 for r in rows):
        raise ValueError(f"closed_loop.{key} must be a non-empty list of [start time s, offset m] rows")
    starts = np.array([float(r[0]) for r in rows])
    dz = np.array([float(r[1]) for r in rows])
    idx = np.searchsorted(starts, np.asarray(t, float), side="right") - 1
    return dz[np.clip(idx, 0, len(dz) - 1)]


@dataclass
class LoopResult:
    """Logged closed loop (arrays per MPC tick unless noted)."""

    t: np.ndarray
    load_pos: np.ndarray          # (n, 3) m, measured
    load_vel: np.ndarray          # (n, 3) m/s
    load_ref: np.ndarray          # (n, 3) m
    f_ee: np.ndarray              # (n, 3) N applied plan input
    base_height: np.ndarray       # (n,) m, true
    base_height0: float
    k: np.ndarray                 # (n, n_parameters)
    y: np.ndarray                 # (n,) measured error m/s^2
    z: np.ndarray                 # (n, d) error-model inputs
    e_pred: np.ndarray            # (n,) the model's prediction at z with the current K
    rti_ms: np.ndarray            # (n,) preparation + feedback
    statuses: list[str] = field(default_factory=list)
    wbc_fallbacks: int = 0
    true_disturbance: np.ndarray | None = None  # (n,) N
    base_plan_height: np.ndarray | None = None  # (n,) m, the plan's base height one stage ahead
    tau_plan: np.ndarray | None = None          # (n, 18) N m, joint_limits.joint_torques of the applied plan input
    tau_max: np.ndarray | None = None           # (18,) N m, the MPC's torque bounds (None: no limit rows)


class LoadMpc:
    """The RTI solver of the load OCP with the per-tick parameters (feet, CoM, references)."""

    def __init__(self, cfg: Config, body: mm.RigidBody, error_model: ErrorModel,
                 limits: jl.JointLimits | None = None) -> None:
        self.cfg = cfg
        self.ocp = mm.build_ocp(cfg, body, error_model, limits)
        self.solver = RTISolver(self.ocp, SolverOptions.from_config(cfg.table("solver")))
        self.error_model = error_model
        self.dt = self.ocp.T / self.ocp.N

    def step(self, x0: np.ndarray, feet: np.ndarray, com_offset: np.ndarray,
             x_ref_stages: np.ndarray, k: np.ndarray, extra: dict[str, np.ndarray] | None = None):
        """One RTI step from x0 with feet (12,), com_offset (3,), x_ref (N+1, 18), K and any
        further parameter blocks in `extra` (the torque map); the Plan."""
        s = self.solver
        for name, value in (extra or {}).items():
            s.set_parameter(name, value)
        s.set_parameter("feet", feet)
        s.set_parameter("com_offset", com_offset)
        s.set_parameter("x_ref", x_ref_stages)
        s.set_parameter("K", k)
        return s.step(x0)


def _interp(traj: np.ndarray, s: float) -> np.ndarray:
    """Linear interpolation of rows of traj at fractional index s (clamped)."""
    s = min(max(s, 0.0), traj.shape[0] - 1.0)
    i = min(int(s), traj.shape[0] - 2)
    a = s - i
    return (1.0 - a) * traj[i] + a * traj[i + 1]


def mpc_state(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, load_pos: np.ndarray,
              load_vel: np.ndarray, foot_ids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x (18,), feet (12,) world, com_offset (3,)) from the Pinocchio state and the load's."""
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    x = np.concatenate([q[0:3], pin.log3(R), R @ v[0:3], R @ v[3:6], load_pos, load_vel])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    feet = np.concatenate([data.oMf[i].translation for i in foot_ids])
    com = pin.centerOfMass(model, data, q, False)
    return x, feet, com - q[0:3]


def run_loop(cfg: Config, task: str, error_model: ErrorModel, k0: np.ndarray, adapt: bool,
             duration_s: float, seed: int = 0, progress=None, task_overrides: dict | None = None) -> LoopResult:
    """One closed-loop run of `task` with the MPC's error model (K = k0, adapted if `adapt`);
    `task_overrides` are deep-merged over the task file (sim_bridge.tasks.load_task)."""
    from sim_bridge.plant import Plant  # heavy (MuJoCo)
    from robot_stack.estimation import FloatingBaseEstimator

    say = progress or (lambda s: None)
    cl = cfg.table("closed_loop")
    plant = Plant(task, seed=seed, **(task_overrides or {}))
    dt = plant.dt
    out = plant.step(0.0, {})
    q, v = out["ground_truth"]["q_pin"].copy(), out["ground_truth"]["v_pin"].copy()
    model = robot("b1_z1")
    data = model.createData()
    body, _ = rigid_body(model, q)
    foot_ids = [model.getFrameId(n, pin.FrameType.BODY) if model.existFrame(n, pin.FrameType.BODY)
                else model.getFrameId(n) for n in FOOT_NAMES]
    wbc = WholeBodyController.from_config_file(overrides=list(cfg.table("wbc").get("overrides", type=list)))
    arm_q0 = wbc.hold_plan(0.0, q).arm_q.copy()
    limits = jl.limits_from_config(cfg.table("bounds"), model, q) if cfg.table("bounds").get(
        "joint_limits", True, type=bool) else None
    torque_map = jl.TorqueMap(model) if limits is not None else None
    mpc = LoadMpc(cfg, body, error_model, limits)
    n_stages = mpc.ocp.N + 1
    m_cfg = cfg.table("model")
    m_load, g = m_cfg.positive("load_mass_kg"), m_cfg.positive("gravity_m_s2")

    est_cfg = Config.load(repo_configs_dir() / "estimation" / "load_acceleration.toml")
    acc_filter = ConstantAccelerationFilter.from_config(est_cfg.table("filter"))
    z_rows = [2, 5][:error_model.input_dim]
    meas = ErrorMeasurement(PointMassLoad(m_load, [0.0, 0.0, -g]).function("dynamics"),
                            input_names=list(error_model.input_names), output_names=["load_acc_z"],
                            locations=lambda x, u: x[z_rows], output_rows=(5,))
    a_cfg = cfg.table("adaptation")
    adapter = KalmanAdapter(error_model, sigma_q=a_cfg.positive("sigma_q"), sigma_r=a_cfg.positive("sigma_r"))
    k = np.asarray(k0, float).copy()
    estimator = None
    if cl.string("state_source", choices=["ground_truth", "estimator"]) == "estimator":
        estimator = FloatingBaseEstimator.from_config(repo_configs_dir() / "estimation" / "b1_z1_base.toml")

    load_pos0 = out["sensors"]["object_q"].copy()
    x0, feet, com_off = mpc_state(model, data, q, v, load_pos0, np.zeros(3), foot_ids)
    x_ref_base = x0.copy()
    x_ref_base[6:12] = 0.0
    x_ref_base[15:18] = 0.0
    base_z0 = q[2]
    horizon_t = np.arange(n_stages) * mpc.dt
    settle_s = cl.number("settle_s", min=0.0)

    mpc_period, wbc_period = 1.0 / cl.positive("mpc_rate_hz"), 1.0 / cl.positive("wbc_rate_hz")
    n_steps = int(round(duration_s / dt))
    next_mpc, next_wbc = 0.0, 0.0
    plan, plan_t = None, 0.0
    tau = np.zeros(len(plant.input_names))
    log: dict[str, list] = {k_: [] for k_ in ("t", "p", "v", "ref", "f", "zb", "k", "y", "z", "e", "ms", "d", "bz", "tau")}
    statuses: list[str] = []
    a_hat = 0.0
    wall0 = time.perf_counter()
    for step in range(n_steps + 1):
        t = step * dt
        if step > 0:
            out = plant.step(t, {})
        sens, gt = out["sensors"], out["ground_truth"]
        load_pos, load_vel = sens["object_q"], sens["object_v"]
        a_hat = float(acc_filter.update(t, load_pos, load_vel).acceleration[2])
        if estimator is not None:
            est = estimator.step(t, sens)
            q, v = est["q"], est["v"]
        else:
            q, v = gt["q_pin"], gt["v_pin"]
        if t + 1e-9 >= next_mpc:
            next_mpc += mpc_period
            x0, feet, com_off = mpc_state(model, data, q, v, load_pos, load_vel, foot_ids)
            f_now = _interp(plan.u, (t - plan_t) / mpc.dt)[mm.IDX_EE_FORCE] if plan is not None else \
                np.array([0.0, 0.0, m_load * g])
            x_load = np.concatenate([load_pos, load_vel])
            sample = meas.measure(t, [a_hat], x_load, f_now)
            if adapt and t >= settle_s:
                adapter.update(sample.z, sample.y)
                k = adapter.stacked_mean()
            ref = np.tile(x_ref_base, (n_stages, 1))
            ref[:, 13] = load_pos0[1] + height_reference(cfg, t + horizon_t, "lateral_reference")
            ref[:, 14] = load_pos0[2] + height_reference(cfg, t + horizon_t)
            extra = None
            if torque_map is not None:
                extra = torque_map.parameters(q)
                extra["base_pose0"] = x_ref_base[0:6]
            plan = mpc.step(x0, feet, com_off, ref, k, extra)
            plan_t = t
            statuses.append(plan.status)
            log["t"].append(t)
            log["p"].append(load_pos.copy())
            log["v"].append(load_vel.copy())
            log["ref"].append(ref[0, 12:15].copy())
            log["f"].append(plan.u[0, mm.IDX_EE_FORCE].copy())
            log["zb"].append(float(gt["q_pin"][2]))
            log["k"].append(k.copy())
            log["y"].append(float(sample.y[0]))
            log["z"].append(sample.z.copy())
            log["e"].append(_mean(error_model, sample.z, k))
            log["ms"].append(plan.total_ms)
            log["bz"].append(float(plan.x[1, 2]))
            if extra is not None:
                log["tau"].append(jl.joint_torques_numpy(plan.u[0], extra))
            log["d"].append(float(gt["disturbance"][0]) if gt["disturbance"].size else 0.0)
            if abs(gt["q_pin"][2] - base_z0) > 4 * cl.positive("fall_height_tolerance_m"):
                say(f"t={t:.2f}s: the robot fell (base height {gt['q_pin'][2]:.3f} m); stopping")
                break
        if t + 1e-9 >= next_wbc:
            next_wbc += wbc_period
            s = (t - plan_t) / mpc.dt
            xs, us = _interp(plan.x, s), _interp(plan.u, s)
            x_next = _interp(plan.x, s + 1.0)
            acc_base = (x_next[6:12] - xs[6:12]) / mpc.dt
            R = pin.exp3(xs[3:6])
            quat_xyzw = pin.Quaternion(R).coeffs()
            a_load = us[mm.IDX_EE_FORCE] / m_load + np.array([0.0, 0.0, -g])
            a_load[2] += _mean(error_model, xs[[14, 17]][:error_model.input_dim], k)
            wplan = WholeBodyPlan(stamp=plan_t, base_pos_world=xs[0:3], base_quat_xyzw=quat_xyzw,
                                  base_vel_world=xs[6:12], base_acc_world=acc_base, arm_q=arm_q0,
                                  contact_forces_world=us[0:12].reshape(4, 3),
                                  ee_force_on_robot_world=-us[mm.IDX_EE_FORCE],
                                  ee_pos_world=xs[12:15], ee_vel_world=xs[15:18], ee_acc_world=a_load)
            tau = wbc.step(t, gt["q_pin"] if estimator is None else q, gt["v_pin"] if estimator is None else v, wplan)
            out = plant.step(t, {"tau": tau})
        if step % 1000 == 0 and step > 0:
            say(f"t={t:.1f}s load z={load_pos[2]:.3f} ref={log['ref'][-1][2]:.3f} "
                f"base z={gt['q_pin'][2]:.3f} K={np.round(k, 2).tolist()} wall={time.perf_counter() - wall0:.1f}s")
    return LoopResult(t=np.array(log["t"]), load_pos=np.array(log["p"]), load_vel=np.array(log["v"]),
                      load_ref=np.array(log["ref"]), f_ee=np.array(log["f"]), base_height=np.array(log["zb"]),
                      base_height0=float(base_z0), k=np.array(log["k"]), y=np.array(log["y"]),
                      z=np.array(log["z"]), e_pred=np.array(log["e"]), rti_ms=np.array(log["ms"]),
                      statuses=statuses, wbc_fallbacks=int(wbc.fallback_ticks),
                      true_disturbance=np.array(log["d"]), base_plan_height=np.array(log["bz"]),
                      tau_plan=np.array(log["tau"]) if log["tau"] else None,
                      tau_max=None if limits is None else limits.tau_max.copy())


def _mean(model: ErrorModel, z: np.ndarray, k: np.ndarray) -> float:
    """e(z; K) of the (single-output) model with coefficients k: phi(z) . K."""
    phi = model.components[0].features.numpy(np.asarray(z, float).reshape(1, -1)).reshape(-1)
    return float(phi @ np.asarray(k, float)[: phi.size])
