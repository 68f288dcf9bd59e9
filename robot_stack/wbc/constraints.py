"""Hard constraints of the whole-body QP, one small class per constraint.

Each writes its rows into views of the solver's preallocated matrices, given at
construction: equalities `A x = b`, inequalities `l <= C x <= u` (proxsuite's form).
Shapes never change; rows of feet that are not in stance are zeroed, not removed.
"""

from __future__ import annotations

import numpy as np

from robot_stack.wbc.configuration import WbcConfiguration
from robot_stack.wbc.plan import WholeBodyPlan
from robot_stack.wbc.qp_layout import QP_INFINITY, QpLayout

N_BASE = 6  # floating-base rows of the dynamics (free-flyer)


def _check_stack_order(cfg: WbcConfiguration, feet: list[str], ee_frame: str) -> None:
    """The QP's force variables x[nv:] are (feet..., ee) in the order of cfg.J_points' rows."""
    if cfg.point_frames != [*feet, ee_frame]:
        raise ValueError(f"configuration point frames {cfg.point_frames} must be feet + [ee] = {[*feet, ee_frame]}")


class FloatingBaseDynamics:
    """The 6 unactuated rows of M a + h = S^T tau + sum J_i^T f_i + J_ee^T f_ee (no tau there)."""

    n_rows = N_BASE

    def __init__(self, layout: QpLayout, feet: list[str], ee_frame: str, A: np.ndarray, b: np.ndarray) -> None:
        self.layout, self.feet, self.ee_frame, self.A, self.b = layout, feet, ee_frame, A, b

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        L = self.layout
        _check_stack_order(cfg, self.feet, self.ee_frame)
        self.A[:, L.a] = cfg.M[:N_BASE]
        self.A[:, L.nv:] = -cfg.J_points[:, :N_BASE].T   # all foot forces, then f_ee
        self.b[:] = -cfg.h[:N_BASE]


class StanceContacts:
    """Stance feet do not accelerate: J_i a + J̇_i v = 0 (world aligned, 3 rows per foot)."""

    def __init__(self, layout: QpLayout, feet: list[str], A: np.ndarray, b: np.ndarray) -> None:
        self.layout, self.feet, self.A, self.b = layout, feet, A, b
        self.n_rows = 3 * len(feet)

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        n = 3 * len(self.feet)
        if plan.stance.all():
            self.A[:, self.layout.a] = cfg.J_points[:n]   # feet come first in the stack
            self.b[:] = -cfg.Jdot_v_points[:n]
            return
        for i, name in enumerate(self.feet):
            rows = slice(3 * i, 3 * i + 3)
            if plan.stance[i]:
                self.A[rows, self.layout.a] = cfg.J_point[name]
                self.b[rows] = -cfg.Jdot_v_point[name]
            else:
                self.A[rows, :] = 0.0
                self.b[rows] = 0.0


class FrictionPyramids:
    """Per foot: |f_x| <= mu f_z, |f_y| <= mu f_z (4 rows), fz_min <= f_z <= fz_max (stance) or f = 0.

    World-axis pyramid for flat ground (normal = world z).
    """

    ROWS_PER_FOOT = 5

    def __init__(self, layout: QpLayout, mu: float, fz_min: float, fz_max: float,
                 C: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        if mu <= 0.0 or fz_min < 0.0 or fz_max <= fz_min:
            raise ValueError(f"friction pyramid needs mu > 0 and 0 <= fz_min < fz_max, got {mu}, {fz_min}, {fz_max}")
        self.layout, self.mu, self.fz_min, self.fz_max, self.C, self.l, self.u = layout, mu, fz_min, fz_max, C, l, u
        self.n_rows = self.ROWS_PER_FOOT * layout.n_feet
        for i in range(layout.n_feet):
            r = self.ROWS_PER_FOOT * i
            fx, fy, fz = layout.foot(i).start, layout.foot(i).start + 1, layout.foot(i).start + 2
            for k, ft in enumerate((fx, fy)):
                self.C[r + 2 * k, ft], self.C[r + 2 * k, fz] = 1.0, -mu    # f_t - mu f_z <= 0
                self.l[r + 2 * k], self.u[r + 2 * k] = -QP_INFINITY, 0.0
                self.C[r + 2 * k + 1, ft], self.C[r + 2 * k + 1, fz] = 1.0, mu  # f_t + mu f_z >= 0
                self.l[r + 2 * k + 1], self.u[r + 2 * k + 1] = 0.0, QP_INFINITY
            self.C[r + 4, fz] = 1.0

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        for i in range(self.layout.n_feet):
            r = self.ROWS_PER_FOOT * i + 4
            if plan.stance[i]:
                self.l[r], self.u[r] = self.fz_min, self.fz_max
            else:
                self.l[r], self.u[r] = 0.0, 0.0


class TorqueLimits:
    """-tau_max <= M_j a + h_j - J_c,j^T f - J_ee,j^T f_ee <= tau_max on the actuated rows."""

    def __init__(self, layout: QpLayout, feet: list[str], ee_frame: str, tau_max: np.ndarray,
                 C: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        self.layout, self.feet, self.ee_frame, self.C, self.l, self.u = layout, feet, ee_frame, C, l, u
        self.tau_max = np.asarray(tau_max, dtype=float)
        if self.tau_max.shape != (layout.nv - N_BASE,) or np.any(self.tau_max <= 0.0):
            raise ValueError(f"tau_max must be ({layout.nv - N_BASE},) positive, got {self.tau_max}")
        self.n_rows = layout.nv - N_BASE

    def update(self, cfg: WbcConfiguration, plan: WholeBodyPlan) -> None:
        L = self.layout
        _check_stack_order(cfg, self.feet, self.ee_frame)
        self.C[:, L.a] = cfg.M[N_BASE:]
        self.C[:, L.nv:] = -cfg.J_points[:, N_BASE:].T
        self.l[:] = -self.tau_max - cfg.h[N_BASE:]
        self.u[:] = self.tau_max - cfg.h[N_BASE:]


def joint_torques(cfg: WbcConfiguration, layout: QpLayout, feet: list[str], ee_frame: str,
                  x: np.ndarray) -> np.ndarray:
    """tau (nv - 6,) N m from a QP solution x (the actuated rows of the dynamics)."""
    _check_stack_order(cfg, feet, ee_frame)
    return cfg.M[N_BASE:] @ x[layout.a] + cfg.h[N_BASE:] - cfg.J_points[:, N_BASE:].T @ x[layout.nv:]
