"""Leg kinematics of a floating-base robot relative to its base, as one compiled CasADi function.

With the base at the origin, unrotated, moving only with its angular velocity omega (base
frame), the foot-centre positions r_i and velocities dr_i relative to the base in base axes are

    r_i  = p_i(q_j),                  dr_i = omega x r_i + J_i(q_j) qdot_j     [m, m/s]

(Pinocchio's frame translation and LOCAL_WORLD_ALIGNED linear velocity at that base pose).
`LegKinematics(model, feet)(joint_q, joint_v, omega)` evaluates them for all feet in one
call of C generated from robot_stack.models.casadi_robot (robot_stack.codegen: compiled once,
cached on disk; CasADi's virtual machine if no compiler is found), on preallocated buffers.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from robot_stack import codegen
from robot_stack.models.casadi_robot import CasadiRobot
from robot_stack.models.numeric_function import NumericFunction


class LegKinematics:
    """`kin(joint_q, joint_v, omega_base) -> (r (n, 3), dr (n, 3))`, base frame [m, m/s]; the arrays
    are the function's buffers, overwritten by the next call. `function`: the SX Function itself."""

    def __init__(self, model, feet: Sequence[str], options: codegen.CodegenOptions | None = None) -> None:
        robot = CasadiRobot(model)
        n_j = model.nv - 6
        jq, jv, omega = ca.SX.sym("joint_q", n_j), ca.SX.sym("joint_v", n_j), ca.SX.sym("omega_base", 3)
        q = ca.vertcat(ca.SX.zeros(6), ca.SX(1.0), jq)       # base at the origin, quat_xyzw = identity
        v = ca.vertcat(ca.SX.zeros(3), omega, jv)
        motions = robot.frame_motions(q, v, list(feet), "LOCAL_WORLD_ALIGNED")
        fn = ca.Function("leg_kinematics", [jq, jv, omega],
                         [ca.vertcat(*[m.translation for m in motions]),
                          ca.vertcat(*[m.velocity[0:3] for m in motions])],
                         ["joint_q", "joint_v", "omega_base"], ["r", "dr"], {"cse": True})
        self.function = fn   # the SX Function (other generated functions call it)
        try:
            fn = codegen.load_function(fn, options or codegen.CodegenOptions())
        except codegen.CompilerNotFoundError:
            pass   # CasADi's virtual machine: the same numbers, slower
        self._fn = NumericFunction(fn, copy=False)
        self.n_feet = len(feet)

    def __call__(self, joint_q: np.ndarray, joint_v: np.ndarray, omega_base) -> tuple[np.ndarray, np.ndarray]:
        r, dr = self._fn(joint_q, joint_v, omega_base)
        return r.reshape(self.n_feet, 3), dr.reshape(self.n_feet, 3)
