"""Helpers for the estimation tests: a B1 + Z1 run in MuJoCo with ground truth beside the estimate.

The robot is held by a joint PD about the scene's home posture (gains from the scene's
[standing_pd] table, static gravity feedforward as in tests/sim_bridge), whose leg targets sway
slowly (knee bend: base height; hip abduction: lateral shift); optionally a lateral push
on the trunk for a while.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot_stack.config import repo_configs_dir
from robot_stack.estimation import FloatingBaseEstimator
from robot_stack.models import robot
from robot_stack.models.state_conversion import quat_xyzw_to_wxyz, rotation_from_quat_wxyz
from sim_bridge.plant import Plant

BASE_CONFIG = repo_configs_dir() / "estimation" / "b1_z1_base.toml"
LEGS = ("FL", "FR", "RL", "RR")

# the test motion (rad, Hz, N, s): small enough that the feet stick
KNEE_AMPLITUDE = 0.05      # thigh += d, calf -= 2 d: about 2.5 cm of base height
KNEE_FREQUENCY = 0.5
HIP_AMPLITUDE = 0.04       # all hips: about 2 cm lateral
HIP_FREQUENCY = 0.7


def static_feedforward(q_pin: np.ndarray, feet: tuple[str, ...]) -> np.ndarray:
    """Joint torques [N m] that hold the robot still on its feet at q_pin (min-norm foot forces)."""
    model = robot("b1_z1")
    data = model.createData()
    g = pin.computeGeneralizedGravity(model, data, q_pin)
    pin.computeJointJacobians(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    Jc = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)[0:3]
                    for f in feet])
    f = np.linalg.lstsq(Jc[:, 0:6].T, g[0:6], rcond=None)[0]
    return g[6:] - Jc[:, 6:].T @ f


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle [rad] of R_a^T R_b."""
    return math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(R_a.T @ R_b) - 1.0))))


def _sway_target(q_home, thigh, calf, hip, t: float) -> np.ndarray:
    d = KNEE_AMPLITUDE * math.sin(2 * math.pi * KNEE_FREQUENCY * t)
    h = HIP_AMPLITUDE * math.sin(2 * math.pi * HIP_FREQUENCY * t)
    return q_home + d * thigh - 2 * d * calf + h * hip


def _push(plant, trunk: int, k: int, force: float, start: float, duration: float) -> None:
    """A lateral push on the trunk: the plant clears xfrc_applied after each substep, so set it
    after the step for the next one."""
    if force and start <= k * plant.dt < start + duration:
        plant.data.xfrc_applied[trunk, 1] = force


@dataclass
class Run:
    """Per-step arrays (rows = steps): estimate, ground truth, true foot positions."""

    t: np.ndarray
    q_est: np.ndarray
    v_est: np.ndarray
    q_true: np.ndarray
    v_true: np.ndarray
    feet_true: np.ndarray      # (N, n_feet, 3) world
    pos_std: np.ndarray        # (N, 3) the filter's own base-position std
    vel_std: np.ndarray
    stance: np.ndarray         # (N, n_feet) the estimator's stance decision
    rejected: int
    object_q: np.ndarray | None = None     # (N, n) measured object position (load / door tasks)
    object_v: np.ndarray | None = None     # (N, n) measured object velocity
    object_acc: np.ndarray | None = None   # (N, n) true object acceleration (mean over the last substep)

    def orientation_error(self) -> np.ndarray:
        return np.array([rotation_angle(rotation_from_quat_wxyz(quat_xyzw_to_wxyz(a[3:7])),
                                        rotation_from_quat_wxyz(quat_xyzw_to_wxyz(b[3:7])))
                         for a, b in zip(self.q_est, self.q_true)])

    def foot_slip_xy(self) -> np.ndarray:
        """Largest horizontal displacement [m] of any true foot from its first position, per step."""
        d = self.feet_true[:, :, 0:2] - self.feet_true[0:1, :, 0:2]
        return np.max(np.linalg.norm(d, axis=2), axis=1)


def run_standing(duration: float, sway: bool = True, push_force: float = 0.0, push_start: float = 1.5,
                 push_duration: float = 0.2, overrides: list[str] | None = None,
                 sensor_hook=None, task: str = "b1_z1_stand", arm_kd: float | None = None,
                 estimator_every: int = 1) -> Run:
    """Run b1_z1_stand for `duration` s at the plant rate with the estimator in the loop.

    The PD uses the noisy encoders (as a controller would); the estimator gets the noisy
    sensors; `sensor_hook(k, sensors)` may alter them (bad-input tests). `arm_kd` [N m s/rad]
    replaces the scene's arm damping gain: the scene's 5 N m s/rad on the wrist (joint6, 1.4e-3
    kg m^2) and the gripper (3.2e-4 kg m^2) exceeds 2 I / dt at 1 kHz, so those joints chatter
    at the Nyquist rate and shake a held load by ~90 m/s^2 rms. `estimator_every`: the estimator
    sees every n-th plant reading (a slower estimator; rows are recorded at its rate).
    """
    from robot_stack.config import Config

    plant = Plant(task)
    cfg = Config.load(BASE_CONFIG).with_overrides(overrides or [])
    est = FloatingBaseEstimator.from_config(cfg)
    names = plant.joint_names
    pd = plant.scene_config.table("standing_pd")
    home = plant.scene_config.table("robot").table("home").table("joint_q")
    q_home = np.array([home.number(n) for n in names])
    legs = np.array([n[:2] in LEGS for n in names])
    kp = np.where(legs, pd.number("kp_leg"), pd.number("kp_arm"))
    kd = np.where(legs, pd.number("kd_leg"), pd.number("kd_arm") if arm_kd is None else arm_kd)
    thigh = np.array(["thigh" in n for n in names], dtype=float)
    calf = np.array(["calf" in n for n in names], dtype=float)
    hip = np.array(["hip" in n for n in names], dtype=float)
    ff = static_feedforward(plant.outputs()["ground_truth"]["q_pin"], est.settings.feet)
    trunk = plant.model.body("trunk").id
    model, data = est.model, est.model.createData()

    out = plant.step(0.0)
    n_steps = int(round(duration / plant.dt))
    rows: dict[str, list] = {k: [] for k in ("t", "qe", "ve", "qt", "vt", "feet", "ps", "vs", "st", "oq", "ov", "oa")}
    for k in range(1, n_steps + 1):
        s = out["sensors"]
        t = float(s["stamp"])
        g = out["ground_truth"]
        if (k - 1) % estimator_every == 0:
            s_est = sensor_hook(k, dict(s)) if sensor_hook else s
            e = est.step(t, s_est)
        else:
            target = _sway_target(q_home, thigh, calf, hip, t) if sway else q_home
            out = plant.step(k * plant.dt, {"tau": ff + kp * (target - s["joint_q"]) - kd * s["joint_v"]})
            _push(plant, trunk, k, push_force, push_start, push_duration)
            continue
        pin.framesForwardKinematics(model, data, g["q_pin"])
        rows["t"].append(t)
        rows["qe"].append(e["q"])
        rows["ve"].append(e["v"])
        rows["qt"].append(g["q_pin"])
        rows["vt"].append(g["v_pin"])
        rows["feet"].append([data.oMf[i].translation.copy() for i in est.foot_ids])
        rows["ps"].append(e["base_pos_std"])
        rows["vs"].append(e["base_vel_std"])
        rows["st"].append(e["stance"])
        if "object_q" in s:
            rows["oq"].append(s["object_q"])
            rows["ov"].append(s["object_v"])
            rows["oa"].append(g["object_acc"])
        target = _sway_target(q_home, thigh, calf, hip, t) if sway else q_home
        tau = ff + kp * (target - s["joint_q"]) - kd * s["joint_v"]
        out = plant.step(k * plant.dt, {"tau": tau})
        _push(plant, trunk, k, push_force, push_start, push_duration)
    a = {k: np.array(v) for k, v in rows.items()}
    obj = [a[k] if len(a[k]) else None for k in ("oq", "ov", "oa")]
    return Run(a["t"], a["qe"], a["ve"], a["qt"], a["vt"], a["feet"], a["ps"], a["vs"], a["st"], est.rejected, *obj)
