"""Hard constraints of the whole-body QP, one small class per constraint.

Each is written once, symbolically (robot_stack.wbc.qp_symbols): `terms(sym)` returns its
rows as CasADi SX expressions, equalities `A x = b` (`EqualityTerms`) or inequalities
`l <= C x <= u` (`InequalityTerms`, proxsuite's form), compiled with the tasks into the QP
function (robot_stack.wbc.qp_data). Shapes never change: rows of feet that are not in
stance are zero rows (or bounds pinned to zero), not removed.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack.wbc.qp_layout import QP_INFINITY, QpLayout
from robot_stack.wbc.qp_symbols import QpSymbols

N_BASE = 6  # floating-base rows of the dynamics (free-flyer)


@dataclass(frozen=True)
class EqualityTerms:
    """A (rows, n_x), b (rows, 1), SX."""

    A: ca.SX
    b: ca.SX


@dataclass(frozen=True)
class InequalityTerms:
    """C (rows, n_x), l (rows, 1), u (rows, 1), SX."""

    C: ca.SX
    l: ca.SX
    u: ca.SX


def check_stack_order(point_frames, feet: list[str], ee_frame: str) -> None:
    """The QP's force variables x[nv:] are (feet..., ee) in the order of the model terms'
    point frames (the rows of J_points)."""
    if list(point_frames) != [*feet, ee_frame]:
        raise ValueError(f"configuration point frames {list(point_frames)} must be feet + [ee] = {[*feet, ee_frame]}")


def _actuation_rows(sym: QpSymbols, rows: slice) -> ca.SX:
    """[M[rows], -J_points[:, rows]^T] (len(rows), n_x): the rows of M a + h - J^T f on x."""
    L, m = sym.layout, sym.model
    C = ca.SX(rows.stop - rows.start, L.n_x)
    C[:, L.a] = m.M[rows, :]
    C[:, L.nv:] = -m.J_points[:, rows].T   # all foot forces, then f_ee
    return C


class FloatingBaseDynamics:
    """The 6 unactuated rows of M a + h = S^T tau + sum J_i^T f_i + J_ee^T f_ee (no tau there)."""

    n_rows = N_BASE

    def __init__(self, layout: QpLayout, feet: list[str], ee_frame: str) -> None:
        self.layout, self.feet, self.ee_frame = layout, feet, ee_frame

    def terms(self, sym: QpSymbols) -> EqualityTerms:
        check_stack_order(sym.model.point_frames, self.feet, self.ee_frame)
        return EqualityTerms(_actuation_rows(sym, slice(0, N_BASE)), -sym.model.h[0:N_BASE])


class StanceContacts:
    """Stance feet do not accelerate: J_i a + J̇_i v = 0 (world aligned, 3 rows per foot);
    the rows of a foot out of stance are zero (plan.stance[i] = 0 multiplies them)."""

    def __init__(self, layout: QpLayout, feet: list[str]) -> None:
        self.layout, self.feet = layout, feet
        self.n_rows = 3 * len(feet)

    def terms(self, sym: QpSymbols) -> EqualityTerms:
        L, m = self.layout, sym.model
        stance = sym.plan("stance")
        A = ca.SX(self.n_rows, L.n_x)
        b = ca.SX(self.n_rows, 1)
        for i, name in enumerate(self.feet):
            rows, src = slice(3 * i, 3 * i + 3), m.point_rows(name)
            A[rows, L.a] = stance[i] * m.J_points[src, :]
            b[rows] = -stance[i] * m.Jdot_v_points[src]
        return EqualityTerms(A, b)


class FrictionPyramids:
    """Per foot: |f_x| <= mu f_z, |f_y| <= mu f_z (4 rows), fz_min <= f_z <= fz_max (stance) or f = 0.

    World-axis pyramid for flat ground (normal = world z).
    """

    ROWS_PER_FOOT = 5

    def __init__(self, layout: QpLayout, mu: float, fz_min: float, fz_max: float) -> None:
        if mu <= 0.0 or fz_min < 0.0 or fz_max <= fz_min:
            raise ValueError(f"friction pyramid needs mu > 0 and 0 <= fz_min < fz_max, got {mu}, {fz_min}, {fz_max}")
        self.layout, self.mu, self.fz_min, self.fz_max = layout, mu, fz_min, fz_max
        self.n_rows = self.ROWS_PER_FOOT * layout.n_feet

    def terms(self, sym: QpSymbols) -> InequalityTerms:
        L, s = self.layout, sym.settings
        mu, fz_min, fz_max = s.add("contact.mu", self.mu), s.add("contact.fz_min", self.fz_min), \
            s.add("contact.fz_max", self.fz_max)
        stance = sym.plan("stance")
        C, l, u = ca.SX(self.n_rows, L.n_x), ca.SX(self.n_rows, 1), ca.SX(self.n_rows, 1)
        for i in range(L.n_feet):
            r = self.ROWS_PER_FOOT * i
            fx, fy, fz = L.foot(i).start, L.foot(i).start + 1, L.foot(i).start + 2
            for k, ft in enumerate((fx, fy)):
                C[r + 2 * k, ft], C[r + 2 * k, fz] = 1.0, -mu          # f_t - mu f_z <= 0
                l[r + 2 * k], u[r + 2 * k] = -QP_INFINITY, 0.0
                C[r + 2 * k + 1, ft], C[r + 2 * k + 1, fz] = 1.0, mu   # f_t + mu f_z >= 0
                l[r + 2 * k + 1], u[r + 2 * k + 1] = 0.0, QP_INFINITY
            C[r + 4, fz] = 1.0
            l[r + 4], u[r + 4] = stance[i] * fz_min, stance[i] * fz_max
        return InequalityTerms(C, l, u)


class TorqueLimits:
    """-tau_max <= M_j a + h_j - J_c,j^T f - J_ee,j^T f_ee <= tau_max on the actuated rows."""

    def __init__(self, layout: QpLayout, feet: list[str], ee_frame: str, tau_max: np.ndarray) -> None:
        self.layout, self.feet, self.ee_frame = layout, feet, ee_frame
        self.tau_max = np.asarray(tau_max, dtype=float)
        if self.tau_max.shape != (layout.nv - N_BASE,) or np.any(self.tau_max <= 0.0):
            raise ValueError(f"tau_max must be ({layout.nv - N_BASE},) positive, got {self.tau_max}")
        self.n_rows = layout.nv - N_BASE

    def terms(self, sym: QpSymbols) -> InequalityTerms:
        check_stack_order(sym.model.point_frames, self.feet, self.ee_frame)
        tau_max = sym.settings.add("limits.tau_max", self.tau_max)
        h_j = sym.model.h[N_BASE:]
        return InequalityTerms(_actuation_rows(sym, slice(N_BASE, self.layout.nv)), -tau_max - h_j, tau_max - h_j)

    @staticmethod
    def torque_offset(sym: QpSymbols) -> ca.SX:
        """h_j (nv - 6, 1): tau = C_tau x + h_j for the rows C_tau of `terms` (the actuated
        rows of the dynamics, tau from a QP solution x)."""
        return sym.model.h[N_BASE:]



class JointPositionLimits:
    """One row per actuated joint on its acceleration a_j (rad/s^2) keeping it inside
    [lo_j, hi_j] (rad): the look-ahead position q_j + v_j T + a_j T^2 / 2 inside the range,
    the velocity after T, v_j + a_j T, no faster than a braking at a_max can stop at the bound
    from the look-ahead position (a velocity damper), and never more than a_max asked of a
    joint. With d_hi = hi_j - q_j - v_j T, d_lo = q_j + v_j T - lo_j (rad):

        u_j = max(min(2 d_hi / T^2, (sqrt(2 a_max max(d_hi, 0)) - v_j) / T), -a_max)
        l_j = min(max(-2 d_lo / T^2, (-sqrt(2 a_max max(d_lo, 0)) - v_j) / T), a_max, u_j)

    The look-ahead term acts near a bound (a PD toward it, q'' = 2 (hi - q) / T^2 - 2 q' / T,
    damping ratio 1 / sqrt(2)); the damper term starts the braking of a fast joint early
    enough that it needs at most a_max; the clip at -a_max (a_max) means a joint moving too
    fast, or outside [lo, hi], is only asked to brake or come back at a_max; a joint at rest
    exactly on a bound may stay (its bound is 0). l_j <= u_j always. A side whose bound allows
    a_max or more toward the limit (u_j >= a_max, l_j <= -a_max: the joint far from it, or not
    moving toward it fast) is written as no bound (+-QP_INFINITY), and a row with neither side
    as a zero row, so that the solver meets the rows only near a limit (far from every limit,
    the QP is the one without the rows); a side engages before the joint's velocity outgrows
    its damper (at v > sqrt(2 a_max d) - a_max T).

    lo_j = q_min,j + margin and hi_j = q_max,j - margin (the model's range), except on a side
    where the posture to keep (`keep`, the configured nominal posture) lies within the margin
    of the limit, a rest stop (the Z1 arm rests folded on its joint2 / joint3 stops, the gripper
    closed on its stop): with `free_rest_stops` that side has no bound (the stop holds the joint,
    the tasks may press it there), else its bound is that posture (not beyond the model's
    limit). T is the horizon (s)."""

    def __init__(self, layout: QpLayout, q_indices, v_indices, q_min: np.ndarray, q_max: np.ndarray,
                 margin: float, horizon: float, max_acceleration: float, keep: np.ndarray | None = None,
                 free_rest_stops: bool = False) -> None:
        self.layout = layout
        self.q_indices = np.asarray(q_indices, dtype=int)
        self.v_indices = np.asarray(v_indices, dtype=int)
        q_min, q_max = np.asarray(q_min, dtype=float), np.asarray(q_max, dtype=float)
        n = self.q_indices.size
        if self.v_indices.shape != (n,) or q_min.shape != (n,) or q_max.shape != (n,):
            raise ValueError(f"joint position limits: {n} q indices need as many v indices and limits")
        if not (np.all(np.isfinite(q_min)) and np.all(np.isfinite(q_max))):
            raise ValueError("joint position limits must be finite")
        if margin < 0.0 or horizon <= 0.0 or max_acceleration <= 0.0:
            raise ValueError(f"joint position limits need margin >= 0, horizon > 0, max_acceleration > 0, "
                             f"got {margin}, {horizon}, {max_acceleration}")
        if np.any(q_max - q_min <= 2.0 * margin):
            raise ValueError(f"margin {margin} rad leaves no range of some joint (smallest range "
                             f"{np.min(q_max - q_min)} rad)")
        keep = q_min + margin if keep is None else np.asarray(keep, dtype=float)
        if keep.shape != (n,):
            raise ValueError(f"keep must have shape ({n},), got {keep.shape}")
        self.q_min, self.q_max = q_min, q_max
        self.lower = np.maximum(q_min, np.minimum(q_min + margin, keep))      #: lo (n,) rad
        self.upper = np.minimum(q_max, np.maximum(q_max - margin, keep))      #: hi (n,) rad
        #: the sides left without a bound (rest stops, with free_rest_stops), (n,) bool each
        self.free_lower = np.asarray(free_rest_stops & (keep < q_min + margin), dtype=bool)
        self.free_upper = np.asarray(free_rest_stops & (keep > q_max - margin), dtype=bool)
        self.margin, self.horizon, self.max_acceleration = float(margin), float(horizon), float(max_acceleration)
        self.n_rows = n

    def bounds(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(l, u) (n_rows,) rad/s^2 at q (nq,), v (nv,): the numbers `terms` writes, in numpy."""
        T, a_max = self.horizon, self.max_acceleration
        vj = np.asarray(v)[self.v_indices]
        ahead = np.asarray(q)[self.q_indices] + vj * T
        d_hi, d_lo = self.upper - ahead, ahead - self.lower
        u = np.maximum(np.minimum(2.0 * d_hi / T ** 2, (np.sqrt(2.0 * a_max * np.maximum(d_hi, 0.0)) - vj) / T),
                       -a_max)
        l = np.minimum(np.maximum(-2.0 * d_lo / T ** 2, (-np.sqrt(2.0 * a_max * np.maximum(d_lo, 0.0)) - vj) / T),
                       a_max)
        l = np.minimum(l, u)
        return (np.where(self.free_lower | (l <= -a_max), -QP_INFINITY, l),
                np.where(self.free_upper | (u >= a_max), QP_INFINITY, u))

    def terms(self, sym: QpSymbols) -> InequalityTerms:
        L, m, s = self.layout, sym.model, sym.settings
        lo, hi = s.add("limits.position_lower", self.lower), s.add("limits.position_upper", self.upper)
        T = s.add("limits.position_horizon_s", self.horizon)
        a_max = s.add("limits.position_max_acceleration", self.max_acceleration)
        free_lo = s.add("limits.position_free_lower", self.free_lower.astype(float))
        free_hi = s.add("limits.position_free_upper", self.free_upper.astype(float))
        C = ca.SX(self.n_rows, L.n_x)
        l, u = ca.SX(self.n_rows, 1), ca.SX(self.n_rows, 1)
        for r, (iq, iv) in enumerate(zip(self.q_indices.tolist(), self.v_indices.tolist())):
            v = m.v[iv]
            ahead = m.q[iq] + v * T                            # where the joint is after T at a = 0
            d_hi, d_lo = hi[r] - ahead, ahead - lo[r]
            damper_hi = (ca.sqrt(2.0 * a_max * ca.fmax(d_hi, 0.0)) - v) / T
            damper_lo = (-ca.sqrt(2.0 * a_max * ca.fmax(d_lo, 0.0)) - v) / T
            u_r = ca.fmax(ca.fmin(2.0 * d_hi / T ** 2, damper_hi), -a_max)
            l_r = ca.fmin(ca.fmin(ca.fmax(-2.0 * d_lo / T ** 2, damper_lo), a_max), u_r)
            no_hi, no_lo = ca.logic_or(free_hi[r] > 0.5, u_r >= a_max), ca.logic_or(free_lo[r] > 0.5, l_r <= -a_max)
            u[r] = ca.if_else(no_hi, QP_INFINITY, u_r)
            l[r] = ca.if_else(no_lo, -QP_INFINITY, l_r)
            C[r, iv] = ca.if_else(ca.logic_and(no_hi, no_lo), 0.0, 1.0)   # a zero row with no bound
        return InequalityTerms(C, l, u)


def solution_function(layout: QpLayout) -> ca.Function:
    """(x (n_x,), C_tau (nv - 6, n_x) row-major, tau_offset (nv - 6,), tau_min, tau_max) ->
    (tau = clip(C_tau x + tau_offset, tau_min, tau_max) N m, a (nv,), foot forces (3 n_feet,),
    f_ee (3,)): what the controller takes from a QP solution x, with C_tau the torque-limit
    rows and tau_offset = h_j (TorqueLimits.torque_offset) at the same state."""
    L = layout
    n_tau = L.nv - N_BASE
    x = ca.SX.sym("x", L.n_x)
    C_tau = ca.SX.sym("C_tau", L.n_x, n_tau)            # column-major: the row-major (n_tau, n_x)
    offset, lo, hi = ca.SX.sym("tau_offset", n_tau), ca.SX.sym("tau_min", n_tau), ca.SX.sym("tau_max", n_tau)
    tau = ca.fmin(ca.fmax(ca.mtimes(C_tau.T, x) + offset, lo), hi)
    return ca.Function("wbc_solution", [x, C_tau, offset, lo, hi], [tau, x[L.a], x[L.forces], x[L.ee_force]],
                       ["x", "C_tau", "tau_offset", "tau_min", "tau_max"], ["tau", "a", "forces", "ee_force"])
