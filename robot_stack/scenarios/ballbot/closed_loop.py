"""The ballbot closed loop in lockstep (plain Python, simulated time).

    plant (1 kHz) --ground-truth (q, v)--> MPC (RTI, 70 Hz) --plan--> feedback node (400 Hz) --tau--> plant

The MPC sees the plant's ground-truth state in the Pinocchio convention (`q_pin`,
`v_pin` from `BallbotMap`) or, with `state_source = "sensors"`, the state read from the
noisy sensors (`state_from_sensors`). Every MPC tick an acceleration-error sample is taken (see
`ErrorSampler`); an adaptive controller feeds it to its `KalmanAdapter` and sets K.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from robot_stack.config import Config
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.kalman_adapter import KalmanAdapter
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.models.robots import ballbot_input_map
from robot_stack.models.state_conversion import (local_omega_to_zyx_rate, rotation_from_quat_wxyz,
                                                 zyx_from_rotation)
from robot_stack.mpc import RTISolver, SolverOptions
from robot_stack.scenarios.ballbot.ocp import (ERROR_INPUTS, STATE_NAMES, acceleration_function,
                                              ballbot_ocp)
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings, LearningSettings
from robot_stack.scenarios.ballbot.feedback_node import FeedbackNode, lqr_gain
from robot_stack.scenarios.ballbot.trajectories import TargetTrajectory

Z_INDEX = np.array([STATE_NAMES.index(n) for n in ERROR_INPUTS])


def tilt_deg(q: np.ndarray) -> float:
    """Angle between the base's z axis and the world's vertical [deg] (ZYX pitch q[3], roll q[4])."""
    c = math.cos(q[3]) * math.cos(q[4])
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


STATE_SOURCES = ("ground_truth", "sensors")


def state_from_sensors(sensors: dict) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) in the Pinocchio convention from the plant's noisy sensors.

    Base ZYX angles from the IMU quaternion (world <- base), their rates from the gyro (the
    base's angular velocity in its own frame), ball position / velocity from odometry, arm
    from the encoders.
    """
    angles = zyx_from_rotation(rotation_from_quat_wxyz(sensors["imu_quat_wxyz"]))
    rates = local_omega_to_zyx_rate(angles, sensors["imu_gyro_body"])
    q = np.concatenate([sensors["ball_xy"], angles, sensors["joint_q"]])
    v = np.concatenate([sensors["ball_vel_xy"], rates, sensors["joint_v"]])
    return q, v


class NominalDynamics:
    """qdd = M^-1 (B(q) u - nle) of a Pinocchio ballbot, in numpy (Pinocchio's aba)."""

    def __init__(self, model: pin.Model, radius: float) -> None:
        self.model, self.data, self.radius = model, model.createData(), radius

    def __call__(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        B = ballbot_input_map(self.model, self.data, q, self.radius)
        return pin.aba(self.model, self.data, q, v, B @ u).copy()


def slope_weights(n_points: int, spacing_s: float) -> np.ndarray:
    """w (n_points,): the least-squares slope of samples v_j at t_j = j * spacing_s is w @ v.

    w_j = (j - mean(j)) / (spacing_s * sum_k (k - mean(k))^2); sum(w) = 0 and w @ t = 1.
    """
    if n_points < 2:
        raise ValueError(f"n_points must be >= 2 for a slope, got {n_points}")
    if not spacing_s > 0:
        raise ValueError(f"spacing_s must be > 0, got {spacing_s}")
    j = np.arange(n_points) - 0.5 * (n_points - 1)
    return j / (spacing_s * float(j @ j))


def acceleration_kernel(n_points: int, spacing_s: float) -> np.ndarray:
    """c (n_points - 1,): the slope of v_0..v_{n-1} equals sum_s c_s a_s when v_{s+1} = v_s + spacing_s a_s.

    c_s = spacing_s * sum_{j > s} w_j (`slope_weights`): a parabolic window, positive, summing to 1.
    """
    w = slope_weights(n_points, spacing_s)
    return spacing_s * np.cumsum(w[::-1])[::-1][1:]


def slope_noise_var(sigma: np.ndarray, n_points: int, spacing_s: float) -> np.ndarray:
    """Variance of the least-squares slope of n_points samples with white noise of std `sigma`.

    12 sigma^2 / (spacing_s^2 n (n^2 - 1)); n = 2 is the two-point difference, 2 sigma^2 / spacing_s^2.
    """
    w = slope_weights(n_points, spacing_s)
    return np.asarray(sigma, dtype=float) ** 2 * float(w @ w)


#: The sensor channel whose noise enters each velocity of the state (`state_from_sensors`):
#: ball odometry for the ball, the gyro for the ZYX angle rates (about the identity near upright),
#: the encoders' rates for the arm.
VELOCITY_NOISE_CHANNELS = (("ball_vel_xy", 2), ("imu_gyro_body", 3), ("joint_v", 3))


def velocity_noise_std(noise: Config, source: str) -> np.ndarray:
    """Std (8,) of the noise on the controller's velocity v [m/s, rad/s]: zero for the ground truth.

    `noise`: the plant task's noise table (`sim_bridge.tasks.Task.noise_table`), the std of each sensor channel.
    """
    if source not in STATE_SOURCES:
        raise ValueError(f"source must be one of {list(STATE_SOURCES)}, got {source!r}")
    if source == "ground_truth":
        return np.zeros(8)
    return np.concatenate([np.full(n, noise.number(ch, min=0.0)) for ch, n in VELOCITY_NOISE_CHANNELS])


class ErrorSampler:
    """Acceleration-error samples from non-overlapping windows of `window` plant steps.

    Each plant step records (q, v) at its start and the nominal acceleration at (q, v,
    tau held over it). `sample(v_now)` fits the slope of the last `window` velocities
    (the last window - 1 recorded ones and v_now, by least squares: `slope_weights`) and
    returns z (13,) and y (8,) = slope - sum_s c_s a_nom_s, with c the parabolic kernel
    (`acceleration_kernel`) by which the slope weighs each step's true acceleration: so y
    is the c-weighted mean of the per-step acceleration error (no bias from the held
    torque), z the c-weighted mean of the steps' states. Successive samples share no
    velocity, so their noise is independent; its variance is `slope_noise_var` of the
    velocity noise (12 sigma^2 / (dt^2 W (W^2 - 1)), about 0.22x that of the two-point
    difference over the same window). A sample needs `window` steps recorded since the
    previous one (None before).
    """

    def __init__(self, nominal: NominalDynamics, window: int, dt: float) -> None:
        if window < 2:
            raise ValueError(f"window must be >= 2 plant steps, got {window}")
        self.nominal, self.window, self.dt = nominal, int(window), float(dt)
        self.kernel = acceleration_kernel(self.window, self.dt)
        self.weights = slope_weights(self.window, self.dt)
        self._v: list[np.ndarray] = []
        self._a: list[np.ndarray] = []
        self._x: list[np.ndarray] = []
        self._since = 0

    def record(self, q: np.ndarray, v: np.ndarray, tau_applied: np.ndarray) -> None:
        """Call once per plant step with the state at its start and the torque held over it."""
        self._v.append(v.copy())
        self._a.append(self.nominal(q, v, tau_applied))
        self._x.append(np.concatenate([q, v]))
        self._since += 1
        if len(self._v) > self.window - 1:
            del self._v[0], self._a[0], self._x[0]

    def sample(self, v_now: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(z, y) over the last window ending at v_now, or None before `window` new steps."""
        if self._since < self.window:
            return None
        self._since = 0
        v = np.vstack([*self._v, v_now])
        y = self.weights @ v - self.kernel @ np.vstack(self._a)
        z = self.kernel @ np.vstack(self._x)
        return z[Z_INDEX], y


@dataclass
class MpcController:
    """One controller of the scenario: the RTI solver, its model and an optional adapter."""

    name: str
    solver: RTISolver
    error_model: ErrorModel | None = None
    adapter: KalmanAdapter | None = None
    info: dict = field(default_factory=dict)

    def set_targets(self, t: float, trajectory: TargetTrajectory) -> None:
        """Preview the end-effector targets over the horizon starting at t [s]."""
        times = t + np.arange(self.solver.N + 1) * self.solver.ocp.dt
        self.solver.set_parameter("ee_target", trajectory.at(times))

    def adapt(self, z: np.ndarray, y: np.ndarray) -> None:
        """One Kalman update with an error sample, then K into the solver."""
        if self.adapter is None:
            return
        self.adapter.update(z[None, :], y[None, :])
        self.solver.set_parameter("K", self.adapter.stacked_mean())


def kalman_sigma_r(learning: LearningSettings, model: ErrorModel, measurement_var: np.ndarray) -> np.ndarray:
    """Per-component measurement-noise variance of the Kalman filter [(m/s^2)^2, (rad/s^2)^2].

    [learning] sigma_r_mode = "true_variance" (paper Sec. IV: the measurement noise fixed to its
    true value): the variance of the error sample's noise (`measurement_var`, from the sensor
    noise, `slope_noise_var`), at least sigma_r_min. "noise_plus_residual" (an option): that
    plus the model's own residual variance on its training tasks
    (`ComponentModel.default_noise_var`: what its features cannot explain), at least
    sigma_r_min. "fixed": sigma_r for every component.
    """
    if learning.sigma_r_mode == "fixed":
        return np.full(model.n_outputs, learning.sigma_r)
    measurement_var = np.asarray(measurement_var, dtype=float)
    if measurement_var.shape != (model.n_outputs,) or np.any(~np.isfinite(measurement_var)) \
            or np.any(measurement_var < 0):
        raise ValueError(f"measurement_var must be {model.n_outputs} finite variances >= 0, got {measurement_var}")
    if learning.sigma_r_mode == "true_variance":
        return np.maximum(measurement_var, learning.sigma_r_min)
    residual = np.array([c.default_noise_var for c in model.components])
    return np.maximum(measurement_var + residual, learning.sigma_r_min)


def kalman_sigma_q(learning: LearningSettings, name: str) -> float:
    """The Kalman random-walk variance of controller `name`: [learning.sigma_q_per_model] name,
    else [learning] sigma_q (per-model values chosen on the training trajectories, README)."""
    return learning.sigma_q_per_model.get(name, learning.sigma_q)


def build_controller(settings: BallbotScenarioSettings, name: str, model: pin.Model, radius: float,
                     error_model: ErrorModel | None = None, name_suffix: str = "",
                     measurement_var: np.ndarray | None = None) -> MpcController:
    """An MPC on `model` (with `error_model` and a KalmanAdapter tuned by [learning] if given).

    `measurement_var` (8,): the variance of the error samples' noise (`kalman_sigma_r`; zeros
    if None, as for ground-truth states).
    """
    ocp = ballbot_ocp(settings, model, radius, error_model, name_suffix)
    solver = RTISolver(ocp, SolverOptions.from_config(settings.solver))
    adapter, info = None, {"n_compilations": solver.n_compilations}
    if error_model is not None:
        lrn = settings.learning
        mvar = np.zeros(error_model.n_outputs) if measurement_var is None else measurement_var
        sigma_r = None if lrn.estimate_sigma_r else kalman_sigma_r(lrn, error_model, mvar)
        adapter = KalmanAdapter(error_model, sigma_q=kalman_sigma_q(lrn, name),
                                sigma_r=None if sigma_r is None else list(sigma_r),
                                init_batch=lrn.sigma_r_batch)
        solver.set_parameter("K", adapter.stacked_mean())
        info["sigma_r"] = None if sigma_r is None else [float(r) for r in sigma_r]
        info["sigma_q"] = kalman_sigma_q(lrn, name)
    return MpcController(name, solver, error_model, adapter, info)


def sampler_noise_var(settings: BallbotScenarioSettings, task_name: str) -> np.ndarray:
    """Variance (8,) of the lockstep error samples' noise for a run on plant task `task_name`
    with the settings' state source (`ErrorSampler`: slope over [learning] accel_window steps)."""
    from sim_bridge.tasks import load_task

    cl = settings.closed_loop
    sigma_v = velocity_noise_std(load_task(task_name).noise_table(), cl.state_source)
    return slope_noise_var(sigma_v, settings.learning.accel_window, 1.0 / cl.plant_rate_hz)


def feedback_node(settings: BallbotScenarioSettings, model: pin.Model, radius: float, dt_plan: float) -> FeedbackNode:
    """The 400 Hz node with its LQR gain from `model` linearised at the settings' home state."""
    fb, cl = settings.feedback, settings.closed_loop
    q0 = np.array(cl.q0, dtype=float)
    q0[3:5] = 0.0
    x_eq = np.concatenate([q0, np.zeros(8)])
    Q = np.diag(np.asarray(fb.lqr_q, dtype=float))
    R = np.diag(np.asarray(fb.lqr_r, dtype=float))
    K = lqr_gain(acceleration_function(model, radius), x_eq, np.zeros(6), Q, R, 1.0 / cl.controller_rate_hz)
    params = BallbotParameters.from_config()
    u_max = np.concatenate([np.full(3, params.motor_torque_limit), model.effortLimit[5:8]])
    return FeedbackNode(K * fb.gain_scale, dt_plan, u_max)


def run_lockstep(settings: BallbotScenarioSettings, controller: MpcController, plant, trajectory: TargetTrajectory,
                 duration_s: float, nominal_model: pin.Model, radius: float,
                 ee_position, progress=None) -> dict:
    """Run the closed loop for `duration_s` simulated seconds; returns logs (numpy arrays).

    `ee_position(q) -> (3,)` evaluates the end effector on the plant's true geometry;
    `nominal_model` gives the error samples' nominal dynamics and the feedback gain.
    The controller's state is the ground truth or the noisy sensors' ([closed_loop]
    state_source); ee, tilt and q_plant are always the true ones.
    Logs at the MPC rate: t, x (as the controller saw it), target, ee, tilt_deg, rti_ms (preparation_ms +
    feedback_ms, and the QP's qp_iterations), status, z, y; at the
    plant rate: t_plant, q_plant, u_plant.
    """
    cl = settings.closed_loop
    plant_dt = 1.0 / cl.plant_rate_hz
    mpc_every = int(round(cl.plant_rate_hz / cl.mpc_rate_hz))
    ctrl_every = int(round(cl.plant_rate_hz / cl.controller_rate_hz))
    fall_deg = cl.fall_tilt_deg
    source = cl.state_source
    sampler = ErrorSampler(NominalDynamics(nominal_model, radius), settings.learning.accel_window, plant_dt)
    node = feedback_node(settings, nominal_model, radius, controller.solver.ocp.dt)
    q0 = np.array(cl.q0, dtype=float)
    plant.reset(q=q0)
    out = plant.step(0.0)
    steps = int(round(duration_s / plant_dt))
    log = {k: [] for k in ("t", "x", "target", "ee", "tilt_deg", "rti_ms", "preparation_ms", "feedback_ms",
                           "qp_iterations", "status", "z", "y", "u_mpc")}
    t_plant, q_plant, u_plant = [], [], []
    tau = np.zeros(6)
    fell = False
    for i in range(steps):
        t = i * plant_dt
        gt = out["ground_truth"]
        q_true = gt["q_pin"]
        q, v = (gt["q_pin"], gt["v_pin"]) if source == "ground_truth" else state_from_sensors(out["sensors"])
        x = np.concatenate([q, v])
        if i > 0:
            sampler.record(q_prev, v_prev, gt["tau_applied"])
        if i % mpc_every == 0:
            sample = sampler.sample(v)
            if sample is not None:
                controller.adapt(*sample)
                log["z"].append(sample[0])
                log["y"].append(sample[1])
            controller.set_targets(t, trajectory)
            plan = controller.solver.step(x)
            node.set_plan(t, plan)
            target = trajectory.at(t)
            log["t"].append(t)
            log["x"].append(x)
            log["target"].append(target)
            log["ee"].append(ee_position(q_true))
            log["tilt_deg"].append(tilt_deg(q_true))
            log["rti_ms"].append(plan.total_ms)
            log["preparation_ms"].append(plan.preparation_ms)
            log["feedback_ms"].append(plan.feedback_ms)
            log["qp_iterations"].append(plan.qp_iterations)
            log["status"].append(plan.status)
            log["u_mpc"].append(plan.u0)
            if progress is not None and len(log["t"]) % 70 == 0:
                progress(f"t = {t:5.2f} s  ee error {np.linalg.norm(log['ee'][-1] - target):.3f} m  "
                         f"tilt {log['tilt_deg'][-1]:.2f} deg  rti {plan.total_ms:.1f} ms")
            if log["tilt_deg"][-1] > fall_deg:
                fell = True
                break
        if i % ctrl_every == 0:
            tau = node.step(t, x)
        t_plant.append(t)
        q_plant.append(q_true)
        u_plant.append(tau)
        q_prev, v_prev = q, v
        out = plant.step(t + plant_dt, {"tau": tau})
    res = {k: np.array(v) for k, v in log.items() if k != "status"}
    res["status"] = log["status"]
    res.update(t_plant=np.array(t_plant), q_plant=np.array(q_plant), u_plant=np.array(u_plant), fell=fell)
    return res


def summarise(settings: BallbotScenarioSettings, logs: dict) -> dict:
    """The run summary: tracking_rmse, final_error, final_ee_error [m], closed_loop_cost, fell,
    max_tilt_deg, RTI step median / p99 [ms], failed QPs."""
    c = settings.cost
    ee_err = logs["ee"] - logs["target"]
    dist = np.linalg.norm(ee_err, axis=1)
    dt = 1.0 / settings.closed_loop.mpc_rate_hz
    w_ee = np.array(c.ee_position, dtype=float)
    w_tilt = np.array(c.tilt, dtype=float)
    w_u = np.array(c.effort, dtype=float)
    cost = dt * 0.5 * (np.sum(ee_err**2 * w_ee) + np.sum(logs["x"][:, 3:5] ** 2 * w_tilt)
                       + np.sum(logs["u_mpc"] ** 2 * w_u))
    rti = logs["rti_ms"][1:] if len(logs["rti_ms"]) > 1 else logs["rti_ms"]
    return {
        "tracking_rmse": float(np.sqrt(np.mean(dist**2))),
        "final_error": float(dist[-1]),
        "final_ee_error": float(dist[-1]),
        "closed_loop_cost": float(cost),
        "fell": bool(logs["fell"]),
        "max_tilt_deg": float(np.max(logs["tilt_deg"])),
        "duration_s": float(logs["t"][-1]),
        "rti_ms_median": float(np.median(rti)),
        "rti_ms_p99": float(np.percentile(rti, 99)),
        "qp_failures": int(sum(s != "ok" for s in logs["status"])),
    }
