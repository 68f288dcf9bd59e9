"""Weighted least-squares tasks of the whole-body QP: each is || A x - b ||^2_W.

One small class per task (mink/pink style), written once, symbolically: `terms(sym)`
returns its rows `A` (rows, n_x), `b` (rows, 1) and `weight` (rows, 1) as CasADi SX
expressions of the model terms at (q, v), the plan's parameters and the task's config
numbers (robot_stack.wbc.qp_symbols). The QP function (robot_stack.wbc.qp_data) adds
A^T W A to the Hessian and -A^T W b to the gradient and compiles them with everything
else. Acceleration tasks are PD laws: desired acceleration = feedforward + kp (reference -
current) + kd (reference rate - current rate), SI units throughout. `constant` tasks have
a constant A (a selection of x) and constant weights: their Hessian part is a constant
diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack.models.casadi_spatial import rotation_from_quat_xyzw
from robot_stack.wbc.qp_layout import QpLayout
from robot_stack.wbc.qp_symbols import QpSymbols
from robot_stack.wbc.rotation_log import log3


@dataclass(frozen=True)
class TaskTerms:
    """A task's rows: A (rows, n_x), b (rows, 1), weight (rows, 1), SX."""

    A: ca.SX
    b: ca.SX
    weight: ca.SX


def _selection(rows: int, n_x: int, columns) -> ca.SX:
    """(rows, n_x) with a structural 1 at (i, columns[i])."""
    A = ca.SX(rows, n_x)
    for i, c in enumerate(columns):
        A[i, int(c)] = 1.0
    return A


class Task:
    """Base: a named task of `n_rows` rows. `constant` tasks have a constant A and weight."""

    constant = False

    def __init__(self, layout: QpLayout, n_rows: int, name: str) -> None:
        self.layout = layout
        self.n_rows = n_rows
        self.name = name

    def terms(self, sym: QpSymbols) -> TaskTerms:  # pragma: no cover - interface
        raise NotImplementedError


class BasePoseTask(Task):
    """Base frame acceleration (world aligned, 6 rows: linear; angular) = PD to the plan's pose:
    b = base_acc + kp [p_ref - p; log3(R_ref R^T)] + kd (base_vel_ref - base_vel) - J̇v."""

    def __init__(self, layout: QpLayout, weight_position: float, weight_orientation: float,
                 kp_position: float, kd_position: float, kp_orientation: float, kd_orientation: float) -> None:
        super().__init__(layout, 6, "base")
        self.weight = np.repeat([weight_position, weight_orientation], 3)   # per row: linear; angular
        self.kp_position, self.kd_position = kp_position, kd_position
        self.kp_orientation, self.kd_orientation = kp_orientation, kd_orientation
        self.kp = np.repeat([kp_position, kp_orientation], 3)
        self.kd = np.repeat([kd_position, kd_orientation], 3)

    def terms(self, sym: QpSymbols) -> TaskTerms:
        L, m, s = self.layout, sym.model, sym.settings
        A = ca.SX(6, L.n_x)
        A[:, L.a] = m.J_base
        quat = sym.plan("base_quat_xyzw")
        R_ref = rotation_from_quat_xyzw(quat / ca.norm_2(quat))
        error = ca.vertcat(sym.plan("base_pos_world") - m.base_pos_world, log3(ca.mtimes(R_ref, m.R_base.T)))
        kp, kd = s.add("base.kp", self.kp), s.add("base.kd", self.kd)
        b = (sym.plan("base_acc_world") + kp * error + kd * (sym.plan("base_vel_world") - m.base_vel_world)
             - m.Jdot_v_base)
        return TaskTerms(A, b, s.add("base.weight", self.weight))


class JointTask(Task):
    """Joint accelerations of a joint group = PD to references (rad): rows select v_indices."""

    constant = True

    def __init__(self, layout: QpLayout, q_indices, v_indices, weight: float, kp: float, kd: float,
                 name: str) -> None:
        super().__init__(layout, len(v_indices), name)
        self.q_indices = np.asarray(q_indices, dtype=int)
        self.v_indices = np.asarray(v_indices, dtype=int)
        self.weight, self.kp, self.kd = weight, kp, kd

    def references(self, sym: QpSymbols) -> tuple[ca.SX, ca.SX | float, ca.SX | float]:
        """(q_ref, v_ref, acc_ref) of the rows."""
        raise NotImplementedError  # pragma: no cover - interface

    def terms(self, sym: QpSymbols) -> TaskTerms:
        s, n = sym.settings, self.n_rows
        q_ref, v_ref, acc_ref = self.references(sym)
        q = ca.vertcat(*[sym.model.q[int(i)] for i in self.q_indices])
        v = ca.vertcat(*[sym.model.v[int(i)] for i in self.v_indices])
        kp, kd = s.add(f"{self.name}.kp", self.kp), s.add(f"{self.name}.kd", self.kd)
        b = acc_ref + kp * (q_ref - q) + kd * (v_ref - v)
        weight = ca.repmat(s.add(f"{self.name}.weight", self.weight), n, 1)
        return TaskTerms(_selection(n, self.layout.n_x, self.v_indices), b, weight)


class ArmJointTask(JointTask):
    """joint1..6 to the plan's arm_q / arm_v / arm_acc."""

    def __init__(self, layout: QpLayout, q_indices, v_indices, weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, q_indices, v_indices, weight, kp, kd, "arm")

    def references(self, sym: QpSymbols):
        return sym.plan("arm_q"), sym.plan("arm_v"), sym.plan("arm_acc")


class GripperTask(JointTask):
    """The gripper joint to the plan's gripper_q (zero rate and feedforward)."""

    def __init__(self, layout: QpLayout, q_indices, v_indices, weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, q_indices, v_indices, weight, kp, kd, "gripper")

    def references(self, sym: QpSymbols):
        return sym.plan("gripper_q"), 0.0, 0.0


class PostureTask(JointTask):
    """All actuated joints toward a nominal posture (legs: plan.leg_q if given), low weight,
    zero rate and feedforward."""

    def __init__(self, layout: QpLayout, q_indices, v_indices, q_nominal, leg_rows, weight: float, kp: float,
                 kd: float) -> None:
        super().__init__(layout, q_indices, v_indices, weight, kp, kd, "posture")
        self.q_nominal = np.asarray(q_nominal, dtype=float).copy()
        self.leg_rows = np.asarray(leg_rows, dtype=int)

    def references(self, sym: QpSymbols):
        nominal = sym.settings.add("posture.q_nominal", self.q_nominal)
        given = sym.plan("has_leg_q") > 0.5
        leg_q = sym.plan("leg_q")
        rows = [nominal[i] for i in range(self.n_rows)]
        for k, r in enumerate(self.leg_rows):
            rows[int(r)] = ca.if_else(given, leg_q[k], nominal[int(r)])
        return ca.vertcat(*rows), 0.0, 0.0


class EndEffectorPositionTask(Task):
    """Tool-point linear acceleration (world) = PD to plan.ee_pos_world (rate ee_vel_world,
    feedforward ee_acc_world, zero when None); weight 0 when the plan has no ee_pos_world."""

    def __init__(self, layout: QpLayout, frame: str, weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, 3, "end_effector")
        self.frame, self.task_weight, self.kp, self.kd = frame, weight, kp, kd

    def terms(self, sym: QpSymbols) -> TaskTerms:
        L, m, s = self.layout, sym.model, sym.settings
        rows = m.point_rows(self.frame)
        A = ca.SX(3, L.n_x)
        A[:, L.a] = m.J_points[rows, :]
        kp, kd = s.add("end_effector.kp", self.kp), s.add("end_effector.kd", self.kd)
        b = (sym.plan("ee_acc_world") + kp * (sym.plan("ee_pos_world") - m.pos_points[rows])
             + kd * (sym.plan("ee_vel_world") - m.vel_points[rows]) - m.Jdot_v_points[rows])
        weight = ca.repmat(s.add("end_effector.weight", self.task_weight) * sym.plan("has_ee_pos_world"), 3, 1)
        return TaskTerms(A, b, weight)


class SwingFootTask(Task):
    """Linear acceleration of each foot out of stance (world) = PD to plan.foot_pos_world (rate
    foot_vel_world, feedforward foot_acc_world); 3 rows per foot, weight w (1 - stance_i): the
    rows of a stance foot weigh nothing (its contact rows hold it); all weigh nothing when the
    plan has no foot_pos_world."""

    def __init__(self, layout: QpLayout, feet: list[str], weight: float, kp: float, kd: float) -> None:
        super().__init__(layout, 3 * len(feet), "swing_foot")
        self.feet, self.task_weight, self.kp, self.kd = list(feet), weight, kp, kd

    def terms(self, sym: QpSymbols) -> TaskTerms:
        L, m, s = self.layout, sym.model, sym.settings
        kp, kd = s.add("swing_foot.kp", self.kp), s.add("swing_foot.kd", self.kd)
        w = s.add("swing_foot.weight", self.task_weight) * sym.plan("has_foot_pos_world")
        stance = sym.plan("stance")
        pos, vel, acc = sym.plan("foot_pos_world"), sym.plan("foot_vel_world"), sym.plan("foot_acc_world")
        A = ca.SX(self.n_rows, L.n_x)
        b = ca.SX(self.n_rows, 1)
        weight = ca.SX(self.n_rows, 1)
        for i, name in enumerate(self.feet):
            rows, src = slice(3 * i, 3 * i + 3), m.point_rows(name)
            A[rows, L.a] = m.J_points[src, :]
            b[rows] = (acc[3 * i: 3 * i + 3] + kp * (pos[3 * i: 3 * i + 3] - m.pos_points[src])
                       + kd * (vel[3 * i: 3 * i + 3] - m.vel_points[src]) - m.Jdot_v_points[src])
            weight[rows] = ca.repmat(w * (1.0 - stance[i]), 3, 1)
        return TaskTerms(A, b, weight)


class ContactForceTask(Task):
    """Foot forces (world, N) = the plan's contact_forces_world."""

    constant = True

    def __init__(self, layout: QpLayout, weight: float) -> None:
        super().__init__(layout, 3 * layout.n_feet, "contact_force")
        self.weight = weight

    def terms(self, sym: QpSymbols) -> TaskTerms:
        L = self.layout
        A = _selection(self.n_rows, L.n_x, range(L.forces.start, L.forces.stop))
        weight = ca.repmat(sym.settings.add("contact_force.weight", self.weight), self.n_rows, 1)
        return TaskTerms(A, sym.plan("contact_forces_world"), weight)


class EndEffectorForceTask(Task):
    """Object force on the robot at the tool point (world, N) = plan.ee_force_on_robot_world."""

    constant = True

    def __init__(self, layout: QpLayout, weight: float) -> None:
        super().__init__(layout, 3, "ee_force")
        self.weight = weight

    def terms(self, sym: QpSymbols) -> TaskTerms:
        L = self.layout
        A = _selection(3, L.n_x, range(L.ee_force.start, L.ee_force.stop))
        weight = ca.repmat(sym.settings.add("ee_force.weight", self.weight), 3, 1)
        return TaskTerms(A, sym.plan("ee_force_on_robot_world"), weight)


class AccelerationRegularisation(Task):
    """Small || a ||^2 term so the Hessian is positive definite."""

    constant = True

    def __init__(self, layout: QpLayout, weight: float) -> None:
        super().__init__(layout, layout.nv, "regularisation")
        self.weight = weight

    def terms(self, sym: QpSymbols) -> TaskTerms:
        L = self.layout
        weight = ca.repmat(sym.settings.add("regularisation.weight", self.weight), L.nv, 1)
        return TaskTerms(_selection(L.nv, L.n_x, range(L.nv)), ca.SX(L.nv, 1), weight)
