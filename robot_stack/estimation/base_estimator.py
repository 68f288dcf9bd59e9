"""Floating-base state estimation of a legged robot from its IMU and joint encoders.

A linear Kalman filter on the world-frame state

    s = (p, v, p_f1, ..., p_fn)   [m, m/s, m]   base origin position, base origin velocity,
                                                 the n foot-centre positions (world)

with the IMU's specific force as the process input (the IMU orientation makes the
filter linear):

    a = R_wi f_imu + g - omega x (omega x r_imu)      (base origin acceleration, world)
    p+ = p + dt v + dt^2/2 a,   v+ = v + dt a,   p_f+ = p_f  (random walk; large in swing),

with white acceleration noise of PSD `accel_psd` (exact discretisation for each dt) and
foot random walks (`stance_foot_psd`, `swing_foot_psd`). The angular acceleration term of
a lever-arm IMU is neglected (B1's IMU sits on the base origin, where it is zero).

Measurements (r_i, dr_i: foot centre position and velocity relative to the base, in the
base frame, from Pinocchio forward kinematics with the encoder angles and rates and the gyro):

    p_fi - p = R r_i                       (3 rows, `kinematic_position_var`)
    v        = -R dr_i                     (3 rows, stance foot at rest; `kinematic_velocity_var`)
    p_fi.z   = foot_contact_height         (1 row, flat ground; optional, `use_foot_height`)

per stance foot; a swing foot is placed at p + R r_i (state and covariance mapped
linearly, nothing fed back into the base), so that `foot_pos_world` stays meaningful and a
foot lands where the leg puts it.

Orientation R (world <- base) and the base angular velocity come from the IMU through the
model's IMU placement; joint angles straight from the encoders, joint rates optionally
low-passed. Output q, v in Pinocchio's convention for the model (free flyer q[3:7]
quat_xyzw; v[0:3] = R^T v_world, v[3:6] = omega_local).

Stance: `contact.rule` "all" (every foot), "input" (inputs["stance_mask"], bool per foot in
`feet` order) or "height" (the predicted foot centre below `foot_contact_height +
height_threshold`).

Bad input (a missing key, a wrong shape, NaN/inf, time going back): with `on_invalid =
"raise"` a ValueError naming the key and no change to the filter; with `"hold"` the
previous estimate is returned unchanged (same stamp, so its age shows) and `rejected` is
incremented (the first call must be valid: there is nothing to hold).

The x, y position and the yaw are unobservable from these sensors: x, y drift as a random
walk (bounded by the stance-foot kinematics, not by an absolute reference); yaw is the IMU's.

Implementation: with `contact.rule = "all"` a tick's kinematics, predict and correct are one
generated, compiled CasADi function (`base_update.py`; equal to the numpy form to rounding).
The other rules run the numpy form: the predict in place with a cached process noise per step
length and stance set, the products with H (entries 0, +-1) as column / row picks, LAPACK's
LU solve called directly, swing feet placed by row / column copies (the same sums as the
matrix products).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
import pinocchio as pin

from robot_stack.config import Config
from robot_stack.estimation.base_update import StanceUpdate, stance_update_function
from robot_stack.estimation.leg_kinematics import LegKinematics
from robot_stack.estimation.lowpass import LowPass

CONTACT_RULES = ("all", "input", "height")


_DGESV = None


def _dgesv():
    """scipy's LAPACK dgesv, imported on first use (scipy.linalg takes ~0.25 s to import, and most
    runs take the state from ground truth and never call it)."""
    global _DGESV
    if _DGESV is None:
        from scipy.linalg import lapack

        _DGESV = lapack.dgesv
    return _DGESV


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (np.cross costs ~15 us a call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
def _rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """rotation_from_quat_wxyz of a float64 (4,) with a nonzero norm (checked by the read): the same
    numbers, without its conversions."""
    q0, q1, q2, q3 = quat_wxyz.tolist()
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, quat_wxyz / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3))
    return R.reshape(3, 3)


INVALID_POLICIES = ("raise", "hold")
SENSOR_KEYS = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")


class _StanceModel(NamedTuple):
    """A stance set's measurement model and index arrays: the stance / swing foot indices, H
    (m, n_state), the variances (m,), H's index form (each row +1 at plus[j]; the first 3k, the
    foot positions, -1 at minus[j]), a measurement buffer y (m,) holding the foot heights, the
    swing feet's state rows (3 per foot) and the base position rows they copy (0, 1, 2 each),
    whether every foot is in stance."""

    stance: np.ndarray
    swing: np.ndarray
    H: np.ndarray
    rvar: np.ndarray
    plus: np.ndarray
    minus: np.ndarray
    y: np.ndarray
    swing_rows: np.ndarray
    swing_base: np.ndarray
    all_feet: bool


@dataclass(frozen=True)
class BaseEstimatorSettings:
    """Every tuning number of the estimator (units in configs/estimation/b1_z1_base.toml)."""

    imu_frame: str
    feet: tuple[str, ...]
    initial_base_xy: tuple[float, float]
    on_invalid: str
    accel_psd: float
    stance_foot_psd: float
    swing_foot_psd: float
    kinematic_position_var: float
    kinematic_velocity_var: float
    use_foot_height: bool
    foot_contact_height: float
    foot_height_var: float
    initial_position_z_var: float
    initial_position_xy_var: float
    initial_velocity_var: float
    initial_foot_var: float
    contact_rule: str
    height_threshold: float
    joint_v_cutoff_hz: float
    gyro_cutoff_hz: float

    @classmethod
    def from_config(cls, cfg: Config) -> "BaseEstimatorSettings":
        """From the [base_estimator] table."""
        proc, meas, init = cfg.table("process"), cfg.table("measurement"), cfg.table("initial")
        contact, lp = cfg.table("contact"), cfg.table("lowpass")
        feet = cfg.get("feet", type=list)
        if not feet or not all(isinstance(f, str) for f in feet):
            raise ValueError(f"{cfg.source}: key '{cfg.path}.feet' must be a non-empty list of frame names")
        xy = cfg.vector("initial_base_xy", length=2)
        return cls(
            imu_frame=cfg.string("imu_frame"), feet=tuple(feet), initial_base_xy=(xy[0], xy[1]),
            on_invalid=cfg.string("on_invalid", choices=INVALID_POLICIES),
            accel_psd=proc.positive("accel_psd"), stance_foot_psd=proc.positive("stance_foot_psd"),
            swing_foot_psd=proc.positive("swing_foot_psd"),
            kinematic_position_var=meas.positive("kinematic_position_var"),
            kinematic_velocity_var=meas.positive("kinematic_velocity_var"),
            use_foot_height=meas.get("use_foot_height", type=bool),
            foot_contact_height=meas.number("foot_contact_height"),
            foot_height_var=meas.positive("foot_height_var"),
            initial_position_z_var=init.positive("position_z_var"),
            initial_position_xy_var=init.positive("position_xy_var"),
            initial_velocity_var=init.positive("velocity_var"), initial_foot_var=init.positive("foot_var"),
            contact_rule=contact.string("rule", choices=CONTACT_RULES),
            height_threshold=contact.number("height_threshold", min=0.0),
            joint_v_cutoff_hz=lp.number("joint_v_cutoff_hz", min=0.0),
            gyro_cutoff_hz=lp.number("gyro_cutoff_hz", min=0.0))


def _vector(inputs: dict, key: str, size: int) -> np.ndarray:
    if key not in inputs:
        raise ValueError(f"inputs lack {key!r}")
    try:
        a = np.asarray(inputs[key], dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"inputs[{key!r}] must be numeric") from err
    if a.shape != (size,):
        raise ValueError(f"inputs[{key!r}] must have shape ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"inputs[{key!r}] must be finite (no NaN/inf), got {a}")
    return a


class FloatingBaseEstimator:
    """Kalman filter on base position/velocity and foot positions (see the module docstring).

    `step(t, sensors)` with the plant's sensor dict (keys imu_quat_wxyz, imu_gyro_body,
    imu_accel_body, joint_q, joint_v in the model's joint order; optional stance_mask)
    returns {"stamp", "q", "v", "base_pos_world", "base_vel_world", "foot_pos_world" (n, 3),
    "stance" (n,) bool, "base_pos_std", "base_vel_std"}.
    """

    def __init__(self, model: pin.Model, settings: BaseEstimatorSettings) -> None:
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("model: the first joint must be a free flyer")
        self.model = model
        self.data = model.createData()
        self.settings = s = settings
        self.n_joints = model.nv - 6
        if model.nq - 7 != self.n_joints:
            raise ValueError("model: only 1-DoF joints after the free flyer are supported")
        if not model.existFrame(s.imu_frame):
            raise ValueError(f"model has no IMU frame {s.imu_frame!r}")
        imu = model.frames[model.getFrameId(s.imu_frame)]
        if imu.parentJoint != 1:
            raise ValueError(f"IMU frame {s.imu_frame!r} must be fixed to the base (joint 1), "
                             f"it hangs on joint {model.names[imu.parentJoint]!r}")
        # frame placement on the base joint: X_base<-imu (the base frame is the free flyer's)
        self.R_base_imu = imu.placement.rotation.copy()
        self.r_imu_base = imu.placement.translation.copy()   # IMU position in the base frame [m]
        for f in s.feet:
            if not model.existFrame(f):
                raise ValueError(f"model has no foot frame {f!r}")
        self.foot_ids = [model.getFrameId(f) for f in s.feet]
        self.n_feet = len(s.feet)
        self.kinematics = LegKinematics(model, s.feet)
        self.gravity = np.asarray(model.gravity.linear, dtype=float).copy()
        self.n_state = 6 + 3 * self.n_feet
        self._joint_v_filter = LowPass(s.joint_v_cutoff_hz)
        self._gyro_filter = LowPass(s.gyro_cutoff_hz)
        self.rejected = 0
        self._stance_models: dict[bytes, _StanceModel] = {}
        self._eye = np.eye(self.n_state)
        self._sizes = ((4,), (3,), (3,), (self.n_joints,), (self.n_joints,))
        self._process_noise: dict[tuple[float, bytes], np.ndarray] = {}
        # an IMU at the base origin, aligned with it (B1): R = R_wi, omega = gyro and no lever-arm
        # term, exactly (the products with I and 0 they skip are exact)
        self._imu_aligned = bool(np.array_equal(self.R_base_imu, np.eye(3)))
        self._imu_at_origin = not np.any(self.r_imu_base)
        self._all_stance = np.ones(self.n_feet, dtype=bool)
        # every foot in stance on every tick: the whole tick (kinematics, predict, correct) is one
        # generated function (base_update.py); the other rules run the numpy form below
        self._stance_update: StanceUpdate | None = None
        if s.contact_rule == "all":
            self._stance_update = StanceUpdate(stance_update_function(
                self.kinematics.function, self.n_feet, self.gravity, self.r_imu_base,
                self._stance_model(self._all_stance).rvar, s.use_foot_height, s.foot_contact_height))
        self.reset()

    @classmethod
    def from_config(cls, cfg: Config | str, model: pin.Model | None = None) -> "FloatingBaseEstimator":
        """From a config (a path or a Config holding [base_estimator]); model defaults to robot("b1_z1")."""
        if not isinstance(cfg, Config):
            cfg = Config.load(cfg)
        if model is None:
            from robot_stack.models.robots import robot

            model = robot("b1_z1")
        return cls(model, BaseEstimatorSettings.from_config(cfg.table("base_estimator")))

    def reset(self) -> None:
        """Forget the estimate; the next step initialises from its measurements."""
        self.stamp: float | None = None
        self.state = np.zeros(self.n_state)
        self.covariance = np.zeros((self.n_state, self.n_state))
        self.stance = self._all_stance
        self._last: dict[str, np.ndarray] | None = None
        self._joint_v_filter.reset()
        self._gyro_filter.reset()

    # -- kinematics --------------------------------------------------------------------
    def _leg_kinematics(self, joint_q: np.ndarray, joint_v: np.ndarray,
                        omega_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Foot positions r (n, 3) and velocities dr (n, 3) relative to the base, base frame
        (one call of the compiled LegKinematics; its buffers, valid until the next call)."""
        return self.kinematics(joint_q, joint_v, omega_base)

    def leg_kinematics_pinocchio(self, joint_q: np.ndarray, joint_v: np.ndarray,
                                 omega_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same as `_leg_kinematics` from Pinocchio's forward kinematics (new arrays; tests compare)."""
        q = np.zeros(self.model.nq)
        q[6] = 1.0
        q[7:] = joint_q
        v = np.zeros(self.model.nv)
        v[3:6] = omega_base
        v[6:] = joint_v
        pin.forwardKinematics(self.model, self.data, q, v)
        r = np.empty((self.n_feet, 3))
        dr = np.empty((self.n_feet, 3))
        for i, fid in enumerate(self.foot_ids):
            r[i] = pin.updateFramePlacement(self.model, self.data, fid).translation
            dr[i] = pin.getFrameVelocity(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        return r, dr

    # -- inputs ------------------------------------------------------------------------
    def _read(self, t: float, inputs: dict) -> tuple:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        if self.stamp is not None and t < self.stamp:
            raise ValueError(f"t = {t} s is before the estimator's time {self.stamp} s (time must not go back)")
        if self.settings.contact_rule != "input":
            sensors = self._read_fast(inputs)
            if sensors is not None:
                return (t, *sensors, None)
        quat = _vector(inputs, "imu_quat_wxyz", 4)
        if not np.linalg.norm(quat) > 0.0:
            raise ValueError("inputs['imu_quat_wxyz'] is zero (no orientation)")
        gyro = _vector(inputs, "imu_gyro_body", 3)
        accel = _vector(inputs, "imu_accel_body", 3)
        jq = _vector(inputs, "joint_q", self.n_joints)
        jv = _vector(inputs, "joint_v", self.n_joints)
        mask = None
        if self.settings.contact_rule == "input":
            if "stance_mask" not in inputs:
                raise ValueError("contact rule 'input' needs inputs['stance_mask']")
            mask = np.asarray(inputs["stance_mask"])
            if mask.shape != (self.n_feet,):
                raise ValueError(f"inputs['stance_mask'] must have shape ({self.n_feet},), got {mask.shape}")
            if mask.dtype != bool:
                if not np.all(np.isin(mask, (0, 1))):
                    raise ValueError(f"inputs['stance_mask'] must be booleans, got {mask}")
                mask = mask.astype(bool)
        return t, quat, gyro, accel, jq, jv, mask

    def _read_fast(self, inputs: dict) -> tuple | None:
        """The five sensor arrays if each is already a float array of its shape, all finite and
        the quaternion nonzero (one check for all); None otherwise (`_read` then checks key by
        key and names the bad one)."""
        try:
            arrays = tuple(inputs[k] for k in SENSOR_KEYS)
        except KeyError:
            return None
        for a, size in zip(arrays, self._sizes):
            if type(a) is not np.ndarray or a.shape != size or a.dtype != np.float64:
                return None
        if not np.isfinite(np.concatenate(arrays)).all():
            return None
        q0, q1, q2, q3 = arrays[0].tolist()
        if not (q0 or q1 or q2 or q3):
            return None
        return arrays

    # -- the node ----------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One estimator tick at time t [s] with the sensor readings (see the class docstring)."""
        try:
            t, quat, gyro, accel, jq, jv, mask = self._read(t, inputs)
        except ValueError:
            if self.settings.on_invalid == "raise" or self._last is None:
                raise
            self.rejected += 1
            return {k: v.copy() for k, v in self._last.items()}
        R_wi = _rotation(quat)
        if self._imu_aligned:
            R, omega = R_wi, gyro
        else:
            R = R_wi @ self.R_base_imu.T             # world <- base
            omega = self.R_base_imu @ gyro           # base angular velocity, base frame
        if self.stamp is None:
            dt = 0.0
            r, dr = self._leg_kinematics(jq, jv, omega)
            self._initialise(t, R, r, dr, mask)
        elif self._stance_update is not None:
            dt = t - self.stamp
            self._tick_all_stance(dt, R, R_wi, accel, omega, jq, jv)
            self.stamp = t
        else:
            dt = t - self.stamp
            r, dr = self._leg_kinematics(jq, jv, omega)
            self._predict(dt, R, R_wi @ accel, omega)
            self.stance = self._stance(R, r, mask)
            self._correct(R, r, dr)
            self.stamp = t
        joint_v = self._joint_v_filter(jv, dt)
        omega_out = self._gyro_filter(omega, dt)
        out = self._outputs(R, jq, joint_v, omega_out)   # new arrays
        if self.settings.on_invalid == "hold":
            self._last = out
            return {k: v.copy() for k, v in out.items()}
        self._last = out   # (only read by "hold")
        return out

    def _stance(self, R: np.ndarray, r: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        s = self.settings
        if s.contact_rule == "all":
            return self._all_stance     # (never written to: outputs copy it)
        if s.contact_rule == "input":
            return mask.copy()
        foot_z = self.state[2] + (r @ R.T)[:, 2]
        return foot_z < s.foot_contact_height + s.height_threshold

    def _initialise(self, t: float, R: np.ndarray, r: np.ndarray, dr: np.ndarray, mask) -> None:
        s = self.settings
        stance = np.ones(self.n_feet, dtype=bool) if s.contact_rule != "input" else mask.copy()
        if not stance.any():
            raise ValueError("the first estimator step needs at least one stance foot to place the base")
        r_world = r @ R.T
        p = np.array([s.initial_base_xy[0], s.initial_base_xy[1],
                      s.foot_contact_height - float(np.mean(r_world[stance, 2]))])
        v = -np.mean((dr @ R.T)[stance], axis=0)
        self.state[0:3] = p
        self.state[3:6] = v
        self.state[6:] = (p + r_world).reshape(-1)
        self.covariance[:] = 0.0
        self.covariance[0, 0] = self.covariance[1, 1] = s.initial_position_xy_var
        self.covariance[2, 2] = s.initial_position_z_var
        self.covariance[3:6, 3:6] = np.eye(3) * s.initial_velocity_var
        self.covariance[6:, 6:] = np.eye(3 * self.n_feet) * s.initial_foot_var
        self.stance = stance
        self.stamp = t

    def _tick_all_stance(self, dt: float, R: np.ndarray, R_wi: np.ndarray, accel: np.ndarray,
                         omega: np.ndarray, jq: np.ndarray, jv: np.ndarray) -> None:
        """Kinematics, predict and correct with every foot in stance: one call of the generated
        function, on its buffers (which become `state` and `covariance`)."""
        su = self._stance_update
        if self.state is not su.state:            # (after reset / initialise: new arrays)
            su.state[:] = self.state
            self.state = su.state
        if self.covariance is not su.covariance:
            su.covariance[:] = self.covariance
            self.covariance = su.covariance
        su.update(dt, self._noise(dt) if dt > 0.0 else None, R, R_wi, accel, omega, jq, jv)

    def _predict(self, dt: float, R: np.ndarray, f_world: np.ndarray, omega_base: np.ndarray) -> None:
        if dt <= 0.0:
            return
        if self._imu_at_origin:
            a = (f_world + self.gravity).tolist()
        else:
            omega_world = R @ omega_base
            lever = R @ self.r_imu_base
            a = (f_world + self.gravity - _cross(omega_world, _cross(omega_world, lever))).tolist()
        x = self.state
        # p += dt v + dt^2/2 a, v += dt a (on floats: the same products and sums as numpy's)
        p0, p1, p2, v0, v1, v2 = x[0:6].tolist()
        h = 0.5 * dt * dt
        x[0:6] = [p0 + (dt * v0 + h * a[0]), p1 + (dt * v1 + h * a[1]), p2 + (dt * v2 + h * a[2]),
                  v0 + dt * a[0], v1 + dt * a[1], v2 + dt * a[2]]
        # P <- F P F^T + Q with F = I + dt E (E: position rows take the velocity): in place
        P = self.covariance
        P[0:3, :] += dt * P[3:6, :]
        P[:, 0:3] += dt * P[:, 3:6]
        # Q: its diagonal (base, then the feet's random walks) and the position-velocity terms
        n = self.n_state
        flat = P.reshape(-1)
        diagonal, cross_term = self._noise(dt)
        flat[::n + 1] += diagonal
        flat[3:3 + 3 * (n + 1):n + 1] += cross_term          # P[i, i + 3], i < 3
        flat[3 * n:3 * n + 3 * (n + 1):n + 1] += cross_term  # P[i + 3, i]

    def _noise(self, dt: float) -> tuple[np.ndarray, float]:
        """Q's diagonal (n_state,) and its position-velocity entry for a step dt under white
        acceleration (base) and the feet's random walks of the current stance (cached per step
        length and stance set: a fixed-rate loop uses one or a few)."""
        key = (dt, self.stance.tobytes())
        entry = self._process_noise.get(key)
        if entry is None:
            s = self.settings
            q = s.accel_psd
            d3, d2, d1 = q * dt ** 3 / 3.0, q * dt ** 2 / 2.0, q * dt
            feet = [(s.stance_foot_psd if st else s.swing_foot_psd) * dt for st in self.stance.tolist() for _ in range(3)]
            entry = (np.array([d3, d3, d3, d1, d1, d1, *feet]), d2)
            if len(self._process_noise) >= 16:
                self._process_noise.clear()
            self._process_noise[key] = entry
        return entry

    def _correct(self, R: np.ndarray, r: np.ndarray, dr: np.ndarray) -> None:
        sm = self._stance_model(self.stance)
        if sm.stance.size:
            self._correct_stance(R, r, dr, sm)
        if sm.swing.size:
            self._place_swing_feet(R, r, sm)

    def _place_swing_feet(self, R: np.ndarray, r: np.ndarray, sm: _StanceModel) -> None:
        """A swing foot is where the leg puts it: p_fi = p + R r_i (+ kinematic noise), a linear
        map of the state applied with its covariance; it never feeds back into the base.

        The map T (identity but for the swing rows, which copy p) applied as row and column
        copies: T x + c and T P T' + diag(noise) are exactly these picks (products with 1 and 0)."""
        x = self.state
        for i in sm.swing.tolist():
            fi = 6 + 3 * i
            x[fi:fi + 3] = x[0:3] + R @ r[i]
        P = self.covariance
        rows, base = sm.swing_rows, sm.swing_base
        P[rows, :] = P[base, :]
        P[:, rows] = P[:, base]
        P[rows, rows] += self.settings.kinematic_position_var

    def _stance_model(self, stance_mask: np.ndarray) -> _StanceModel:
        """H, the measurement variances, H's index form and the buffers for a stance set (cached)."""
        mask_key = stance_mask.tobytes()
        sm = self._stance_models.get(mask_key)
        if sm is None:
            s = self.settings
            stance = np.flatnonzero(stance_mask)
            swing = np.flatnonzero(~stance_mask)
            key = [int(i) for i in stance]
            k = len(key)
            m = 6 * k + (k if s.use_foot_height else 0)
            H = np.zeros((m, self.n_state))
            rvar = np.empty(m)
            I3 = np.eye(3)
            for n, i in enumerate(key):
                fi = 6 + 3 * i
                H[3 * n:3 * n + 3, 0:3] = -I3                       # p_fi - p = R r_i
                H[3 * n:3 * n + 3, fi:fi + 3] = I3
                H[3 * k + 3 * n:3 * k + 3 * n + 3, 3:6] = I3        # v = -R dr_i
                if s.use_foot_height:
                    H[6 * k + n, fi + 2] = 1.0                      # p_fi.z = contact height
            rvar[0:3 * k] = s.kinematic_position_var
            rvar[3 * k:6 * k] = s.kinematic_velocity_var
            rvar[6 * k:] = s.foot_height_var
            # every row of H is +1 at plus[j], and the first 3k rows -1 at minus[j]
            plus = np.array([int(np.flatnonzero(row > 0)[0]) for row in H], dtype=np.intp)
            minus = np.array([int(np.flatnonzero(row < 0)[0]) for row in H[:3 * k]], dtype=np.intp)
            y = np.full(m, s.foot_contact_height)
            swing_rows = np.array([6 + 3 * i + j for i in swing for j in range(3)], dtype=np.intp)
            swing_base = np.array([j for _ in swing for j in range(3)], dtype=np.intp)
            sm = _StanceModel(stance, swing, H, rvar, plus, minus, y, swing_rows, swing_base,
                              bool(stance_mask.all()))
            self._stance_models[mask_key] = sm
        return sm

    def _correct_stance(self, R: np.ndarray, r: np.ndarray, dr: np.ndarray, sm: _StanceModel) -> None:
        H, rvar, plus, minus = sm.H, sm.rvar, sm.plus, sm.minus
        k = sm.stance.size
        n_pos = 3 * k
        if not sm.all_feet:
            r, dr = r[sm.stance], dr[sm.stance]
        y = sm.y                                   # (its foot-height rows hold the contact height)
        RT = R.T
        y[0:n_pos] = (r @ RT).reshape(-1)
        y[n_pos:6 * k] = -(dr @ RT).reshape(-1)
        P = self.covariance
        # products with H (entries 0, +-1, at most two per row) as column / row picks: the same
        # sums as the matrix products (x - y rounds once either way)
        PHt = P.take(plus, axis=1)
        PHt[:, 0:n_pos] -= P.take(minus, axis=1)
        S = PHt.take(plus, axis=0)
        S[0:n_pos] -= PHt.take(minus, axis=0)
        S.reshape(-1)[::S.shape[0] + 1] += rvar   # + R (its diagonal)
        x = self.state
        Hx = x.take(plus)
        Hx[0:n_pos] -= x.take(minus)
        # K = P H' S^-1 from S K' = H P: LAPACK's LU solve (dgesv, as numpy.linalg.solve) without
        # numpy's wrapper; PHt.T is the Fortran-ordered right-hand side it takes
        _, _, Kt, info = _dgesv()(S, PHt.T)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular innovation covariance (dgesv info {info})")
        K = np.ascontiguousarray(Kt).T   # (numpy.linalg.solve's layout: BLAS then sums K @ e in its order)
        self.state = x + K @ (y - Hx)
        I_KH = self._eye - K @ H
        P = I_KH @ P @ I_KH.T + (K * rvar) @ K.T   # Joseph form
        P += P.T
        P *= 0.5
        self.covariance = P

    def _outputs(self, R: np.ndarray, joint_q: np.ndarray, joint_v: np.ndarray,
                 omega_base: np.ndarray) -> dict[str, np.ndarray]:
        x = self.state.copy()                       # the position / velocity / feet outputs are views of it
        p, v_world = x[0:3], x[3:6]
        quat = np.empty(4)                          # quat_wxyz_from_rotation, inline: w >= 0
        mujoco.mju_mat2Quat(quat, R.reshape(9))
        if quat[0] < 0.0:
            np.negative(quat, out=quat)
        q = np.concatenate((p, quat[1:4], quat[0:1], joint_q))   # quat_xyzw
        v = np.concatenate((R.T @ v_world, omega_base, joint_v))
        std = np.sqrt(self.covariance.diagonal()[0:6])
        return {"stamp": np.array(self.stamp), "q": q, "v": v, "base_pos_world": p, "base_vel_world": v_world,
                "foot_pos_world": x[6:].reshape(self.n_feet, 3), "stance": self.stance.copy(),
                "base_pos_std": std[0:3], "base_vel_std": std[3:6]}
