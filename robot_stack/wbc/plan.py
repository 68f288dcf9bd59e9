"""`WholeBodyPlan`: what the MPC asks of the whole-body controller at one instant.

Frames and units (all SI):
- world: the inertial frame, z up (MuJoCo's and Pinocchio's world).
- base: the floating base frame `base` of the Pinocchio model, i.e. q[0:7]
  (position of its origin in world, quaternion world <- base in (x, y, z, w) order).
- Velocities and accelerations of the base are "world aligned": linear velocity of the
  base origin and angular velocity, both expressed in world axes (Pinocchio's
  LOCAL_WORLD_ALIGNED); accelerations are classical (d/dt of those velocities).
- Legs and feet follow the Pinocchio model's leg order FR, FL, RR, RL
  (`FOOT_NAMES`; leg joints hip, thigh, calf per leg, the model's v[6:18]).
- Forces are the forces acting ON the robot, in world axes: the ground on each foot,
  the object on the tool point (the gripper applies the opposite one to the object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Feet in the order of `contact_forces_world` rows and `stance` entries (the model's leg order).
FOOT_NAMES = ("FR_foot", "FL_foot", "RR_foot", "RL_foot")
N_FEET = len(FOOT_NAMES)
N_ARM = 6
N_LEG_JOINTS = 12
_QUAT_NORM_TOLERANCE = 1e-3  # a plan quaternion this far from unit norm is rejected


def _zeros(n: int):
    return field(default_factory=lambda: np.zeros(n))


@dataclass
class WholeBodyPlan:
    """References for one WBC tick (see module docstring for frames).

    stamp                    s      time the plan refers to (the state it was computed from)
    base_pos_world           (3,)   m      base origin position
    base_quat_xyzw           (4,)   1      base orientation, world <- base (Pinocchio q[3:7] order)
    base_vel_world           (6,)   m/s, rad/s  (linear, angular), world aligned
    base_acc_world           (6,)   m/s^2, rad/s^2  feedforward (linear, angular), classical
    arm_q, arm_v, arm_acc    (6,)   rad, rad/s, rad/s^2  joint1..6 references
    gripper_q                ()     rad    gripper joint set-point (the gripper command)
    contact_forces_world     (4, 3) N      ground force on each foot (FOOT_NAMES order)
    ee_force_on_robot_world  (3,)   N      force of the object on the robot at `tool_point`
    stance                   (4,)   bool   feet in contact (FOOT_NAMES order)
    leg_q                    (12,) | None rad  optional leg joint references (posture task)
    ee_pos_world, ee_vel_world, ee_acc_world  (3,) | None  optional tool-point position task
    foot_pos_world, foot_vel_world, foot_acc_world  (4, 3) | None  m, m/s, m/s^2  optional
                             swing-foot targets (FOOT_NAMES order; tracked only for feet
                             out of stance; without them a swing foot has no task)
    """

    stamp: float
    base_pos_world: np.ndarray
    base_quat_xyzw: np.ndarray
    base_vel_world: np.ndarray = _zeros(6)
    base_acc_world: np.ndarray = _zeros(6)
    arm_q: np.ndarray = _zeros(N_ARM)
    arm_v: np.ndarray = _zeros(N_ARM)
    arm_acc: np.ndarray = _zeros(N_ARM)
    gripper_q: float = 0.0
    contact_forces_world: np.ndarray = field(default_factory=lambda: np.zeros((N_FEET, 3)))
    ee_force_on_robot_world: np.ndarray = _zeros(3)
    stance: np.ndarray = field(default_factory=lambda: np.ones(N_FEET, dtype=bool))
    leg_q: np.ndarray | None = None
    ee_pos_world: np.ndarray | None = None
    ee_vel_world: np.ndarray | None = None
    ee_acc_world: np.ndarray | None = None
    foot_pos_world: np.ndarray | None = None
    foot_vel_world: np.ndarray | None = None
    foot_acc_world: np.ndarray | None = None

    _SHAPES = {"base_pos_world": (3,), "base_quat_xyzw": (4,), "base_vel_world": (6,), "base_acc_world": (6,),
               "arm_q": (N_ARM,), "arm_v": (N_ARM,), "arm_acc": (N_ARM,), "contact_forces_world": (N_FEET, 3),
               "ee_force_on_robot_world": (3,), "leg_q": (N_LEG_JOINTS,), "ee_pos_world": (3,),
               "ee_vel_world": (3,), "ee_acc_world": (3,), "foot_pos_world": (N_FEET, 3),
               "foot_vel_world": (N_FEET, 3), "foot_acc_world": (N_FEET, 3)}

    def __post_init__(self) -> None:
        """Convert to float arrays (views into the plan's own parameter vector, see pack);
        ValueError naming the field on a wrong shape."""
        vector = np.zeros(N_PARAMETERS)
        views = {}
        fields = self.__dict__
        for name, shape, where in _ARRAY_FIELDS:
            value = fields[name]
            if value is None:
                if name in _OPTIONAL:
                    continue
                raise ValueError(f"WholeBodyPlan.{name} must not be None")
            arr = value if type(value) is np.ndarray else np.asarray(value, dtype=float)
            if arr.shape != shape:
                raise ValueError(f"WholeBodyPlan.{name} must have shape {shape}, got {arr.shape}")
            view = vector[where] if len(shape) == 1 else vector[where].reshape(shape)
            view[...] = arr
            fields[name] = views[name] = view
        self._vector, self._views = vector, views
        stance = np.asarray(self.stance)
        if stance.shape != (N_FEET,):
            raise ValueError(f"WholeBodyPlan.stance must have shape ({N_FEET},), got {stance.shape}")
        self.stance = stance.astype(bool)
        self.stamp = float(self.stamp)
        self.gripper_q = float(self.gripper_q)
        if self.ee_pos_world is None and (self.ee_vel_world is not None or self.ee_acc_world is not None):
            raise ValueError("WholeBodyPlan.ee_vel_world / ee_acc_world need ee_pos_world")
        if self.foot_pos_world is None and (self.foot_vel_world is not None or self.foot_acc_world is not None):
            raise ValueError("WholeBodyPlan.foot_vel_world / foot_acc_world need foot_pos_world")

    def problem(self) -> str | None:
        """Why this plan cannot be used (non-finite field, wrong shape, bad quaternion), or None."""
        return self.pack(np.empty(N_PARAMETERS))

    def pack(self, out: np.ndarray) -> str | None:
        """Write the plan into the QP's parameter vector `out` (N_PARAMETERS,) (layout:
        PARAMETER_FIELDS) and return why it cannot be used (what `problem` returns), or None.
        `out` holds garbage when a problem is returned.

        The array fields are views into the plan's own vector (made in __post_init__), so
        changing them in place costs nothing here; a field assigned anew is checked and copied."""
        if not math.isfinite(self.stamp):
            return "stamp is not finite"
        if not math.isfinite(self.gripper_q):
            return "gripper_q is not finite"
        fields, vector, views = self.__dict__, self._vector, self._views
        for name, shape, where in _ARRAY_FIELDS:
            value = fields[name]
            if value is not None and value is views.get(name) and value.base is vector:
                continue                                   # a view into the vector: already there
            if value is None:
                if name not in _OPTIONAL:
                    return f"{name} must have shape {shape}"
                vector[where] = 0.0
                continue
            if not isinstance(value, np.ndarray) or value.shape != shape:
                return f"{name} must have shape {shape}"
            vector[where] = value.reshape(-1) if len(shape) > 1 else value
        floats = vector[_FLOATS]
        if not math.isfinite(float(floats @ floats)):  # NaN / inf anywhere (or |x| > 1e154): one BLAS call
            for name, _, where in _ARRAY_FIELDS:
                value = vector[where]
                if fields[name] is not None and not math.isfinite(float(value @ value)):
                    return f"{name} is not finite"
            return "a field is too large (|x| > 1e154)"
        stance = self.stance
        if type(stance) is not np.ndarray:
            stance = np.asarray(stance)
        if stance.shape != (N_FEET,):
            return f"stance must have shape ({N_FEET},)"
        vector[_STANCE] = stance if stance.dtype == bool else stance.astype(bool)
        quat = vector[_QUAT]
        if abs(math.sqrt(float(quat @ quat)) - 1.0) > _QUAT_NORM_TOLERANCE:
            return "base_quat_xyzw is not a unit quaternion"
        vector[_GRIPPER] = self.gripper_q
        vector[_HAS_LEG_Q] = fields["leg_q"] is not None
        vector[_HAS_EE_POS] = fields["ee_pos_world"] is not None
        vector[_HAS_FOOT_POS] = fields["foot_pos_world"] is not None
        out[:] = vector
        return None


#: The plan as the parameter vector of the QP's generated function, (name, size) in order:
#: the array fields (optional ones zero when None), then gripper_q, stance (0/1) and the
#: flags has_leg_q, has_ee_pos_world, has_foot_pos_world (0/1: the optional field is given).
#: ee_vel_world, ee_acc_world, foot_vel_world and foot_acc_world are zero when None (their
#: task's rate and feedforward).
PARAMETER_FIELDS: tuple[tuple[str, int], ...] = (
    *((name, int(np.prod(shape))) for name, shape in WholeBodyPlan._SHAPES.items()),
    ("gripper_q", 1), ("stance", N_FEET), ("has_leg_q", 1), ("has_ee_pos_world", 1), ("has_foot_pos_world", 1))
_OFFSETS = np.cumsum([0] + [n for _, n in PARAMETER_FIELDS])
#: name -> slice of the parameter vector
PARAMETER_SLICES: dict[str, slice] = {name: slice(int(a), int(a) + n)
                                      for (name, n), a in zip(PARAMETER_FIELDS, _OFFSETS)}
N_PARAMETERS = int(_OFFSETS[-1])
_OPTIONAL = ("leg_q", "ee_pos_world", "ee_vel_world", "ee_acc_world", "foot_pos_world", "foot_vel_world",
             "foot_acc_world")
_ARRAY_FIELDS = tuple((name, shape, PARAMETER_SLICES[name]) for name, shape in WholeBodyPlan._SHAPES.items())
_FLOATS = slice(0, PARAMETER_SLICES["gripper_q"].start)
_GRIPPER = PARAMETER_SLICES["gripper_q"].start
_STANCE = PARAMETER_SLICES["stance"]
_QUAT = PARAMETER_SLICES["base_quat_xyzw"]
_HAS_LEG_Q = PARAMETER_SLICES["has_leg_q"].start
_HAS_EE_POS = PARAMETER_SLICES["has_ee_pos_world"].start
_HAS_FOOT_POS = PARAMETER_SLICES["has_foot_pos_world"].start
