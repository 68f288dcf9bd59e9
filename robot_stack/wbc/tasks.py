"""Weighted least-squares tasks of the whole-body QP: each is || A x - b ||^2_W.

One small class per task (mink/pink style). Each owns preallocated `A` (rows, n_x),
`b` (rows,) and `weight` (rows,) and refills them in `update(cfg, plan)`; the solver
adds A^T W A to the Hessian and -A^T W b to the gradient. Acceleration tasks are PD
laws: desired acceleration = feedforward + kp (reference - current) + kd (reference
rate - current rate), SI units throughout.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robot_stack.wbc.configuration import WbcConfiguration
from robot_stack.wbc.plan import WholeBodyPlan
from robot_stack.wbc.qp_layout import QpLayout


class Task:
    """Base: preallocated rows of one task. `constant` tasks never change A or weight after
    construction (the solver caches their Hessian part)."""

    constant = False

    def __init__(self, layout: QpLayout, n_rows: int) -> None:
        self.layout = layout
        self.A = np.zeros((n_rows, layout.n_x))
        self.b = np.zeros(n_rows)
        self.weight = np.zeros(n_rows)

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def error(self, x: np.ndarray) -> np.ndarray:
        """Residual A x - b at a solution x."""
        return self.A @ x - self.b


class BasePoseTask(Task):
    """Base frame acceleration (world aligned, 6 rows: linear; angular) = PD to the plan's pose."""

    def __init__(self, layout: QpLayout, weight_position: float, weight_orientation: float,
                 kp_position: float, kd_position: float, kp_orientation: float, kd_orientation: float) -> None:
        super().__init__(layout, 6)
        self.weight[0:3] = weight_position
        self.weight[3:6] = weight_orientation
        self.kp_position, self.kd_position = kp_position, kd_position
        self.kp_orientation, self.kd_orientation = kp_orientation, kd_orientation
        self._kp = np.repeat([kp_position, kp_orientation], 3)   # per row: linear; angular
        self._kd = np.repeat([kd_position, kd_orientation], 3)
        self._pose_error = np.zeros(6)
        self.position_error = self._pose_error[0:3]            # views: (linear; angular) world
        self.orientation_error_world = self._pose_error[3:6]

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        self.A[:, self.layout.a] = cfg.J_base
        R_ref = pin.Quaternion(plan.base_quat_xyzw).normalized().toRotationMatrix()
        self.position_error[:] = plan.base_pos_world - cfg.base_pos_world
        self.orientation_error_world[:] = pin.log3(R_ref @ cfg.R_base.T)
        self.b[:] = (plan.base_acc_world + self._kp * self._pose_error
                     + self._kd * (plan.base_vel_world - cfg.base_vel_world)) - cfg.Jdot_v_base


class JointTask(Task):
    """Joint accelerations of a joint group = PD to references (rad)."""

    constant = True

    def __init__(self, layout: QpLayout, q_indices: np.ndarray, v_indices: np.ndarray,
                 weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, len(v_indices))
        self.q_indices = np.asarray(q_indices, dtype=int)
        self.v_indices = np.asarray(v_indices, dtype=int)
        self.A[np.arange(len(v_indices)), self.v_indices] = 1.0
        self.weight[:] = weight
        self.kp, self.kd = kp, kd
        self.q_ref = np.zeros(len(v_indices))
        self.v_ref = np.zeros(len(v_indices))
        self.acc_ref = np.zeros(len(v_indices))

    def set_reference(self, q_ref, v_ref=None, acc_ref=None) -> None:
        self.q_ref[:] = q_ref
        self.v_ref[:] = 0.0 if v_ref is None else v_ref
        self.acc_ref[:] = 0.0 if acc_ref is None else acc_ref

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan | None = None) -> None:
        self.b[:] = (self.acc_ref + self.kp * (self.q_ref - cfg.q[self.q_indices])
                     + self.kd * (self.v_ref - cfg.v[self.v_indices]))


class ArmJointTask(JointTask):
    """joint1..6 to the plan's arm_q / arm_v / arm_acc."""

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        self.set_reference(plan.arm_q, plan.arm_v, plan.arm_acc)
        super().update(cfg, plan)


class GripperTask(JointTask):
    """The gripper joint to the plan's gripper_q."""

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        self.q_ref[0] = plan.gripper_q
        super().update(cfg, plan)


class PostureTask(JointTask):
    """All actuated joints toward a nominal posture (legs: plan.leg_q if given), low weight."""

    def __init__(self, layout: QpLayout, q_indices, v_indices, q_nominal: np.ndarray, leg_rows: np.ndarray,
                 weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, q_indices, v_indices, weight, kp, kd)
        self.q_nominal = np.asarray(q_nominal, dtype=float).copy()
        self.leg_rows = np.asarray(leg_rows, dtype=int)

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        self.q_ref[:] = self.q_nominal
        if plan.leg_q is not None:
            self.q_ref[self.leg_rows] = plan.leg_q
        super().update(cfg, plan)


class EndEffectorPositionTask(Task):
    """Tool-point linear acceleration (world) = PD to plan.ee_pos_world; weight 0 when the plan has none."""

    def __init__(self, layout: QpLayout, frame: str, weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, 3)
        self.frame, self.task_weight, self.kp, self.kd = frame, weight, kp, kd

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        if plan.ee_pos_world is None:
            self.weight[:] = 0.0
            return
        self.weight[:] = self.task_weight
        self.A[:, self.layout.a] = cfg.J_point[self.frame]
        v_ref = plan.ee_vel_world if plan.ee_vel_world is not None else 0.0
        acc_ref = plan.ee_acc_world if plan.ee_acc_world is not None else 0.0
        self.b[:] = (acc_ref + self.kp * (plan.ee_pos_world - cfg.pos_point_world[self.frame])
                     + self.kd * (v_ref - cfg.vel_point_world[self.frame]) - cfg.Jdot_v_point[self.frame])


class ContactForceTask(Task):
    """Foot forces (world, N) = the plan's contact_forces_world."""

    constant = True

    def __init__(self, layout: QpLayout, weight: float) -> None:
        super().__init__(layout, 3 * layout.n_feet)
        self.A[:, layout.forces] = np.eye(3 * layout.n_feet)
        self.weight[:] = weight

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        self.b[:] = plan.contact_forces_world.reshape(-1)


class EndEffectorForceTask(Task):
    """Object force on the robot at the tool point (world, N) = plan.ee_force_on_robot_world."""

    constant = True

    def __init__(self, layout: QpLayout, weight: float) -> None:
        super().__init__(layout, 3)
        self.A[:, layout.ee_force] = np.eye(3)
        self.weight[:] = weight

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        self.b[:] = plan.ee_force_on_robot_world


class AccelerationRegularisation(Task):
    """Small || a ||^2 term so the Hessian is positive definite."""

    constant = True

    def __init__(self, layout: QpLayout, weight: float) -> None:
        super().__init__(layout, layout.nv)
        self.A[:, layout.a] = np.eye(layout.nv)
        self.weight[:] = weight

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        pass
