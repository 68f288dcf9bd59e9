"""Object models in CasADi SX, in the style of CasadiRobot: a point-mass load
and a door on a hinge. Inputs and outputs are SX columns (numbers are accepted
too); `function(name)` returns a casadi.Function for code generation.

PointMassLoad: state x = [p; v] (m, m/s, world frame), input the force on the
load f (N, world), error e (m/s^2, the learned acceleration error):
    v_dot = f / m + g + e.

DoorHinge: state x = [alpha; alpha_dot] (rad, rad/s) about a hinge axis through
`hinge_position` (world); the handle at alpha = 0 sits at `handle_position_at_zero`
(world) and moves on a circle about the axis:
    p_handle(alpha) = o + R(axis, alpha) (h0 - o),
    tau_f = axis . ((p_handle - o) x f)   (a force f at the handle, N -> N m),
    I alpha_ddot = tau_f - d alpha_dot - k (alpha - alpha_rest)
                   - tau_c tanh(alpha_dot / v_c) + e,
with I the door's inertia about the hinge (kg m^2), d damping (N m s/rad), k
stiffness (N m/rad), tau_c the Coulomb torque (N m) smoothed over the velocity
v_c (rad/s), e the torque error (N m). Damping, stiffness and Coulomb default to 0.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from robot_stack.models.casadi_spatial import cross, rotation_axis_angle


def _column(x: Any, n: int, name: str) -> ca.SX:
    if isinstance(x, ca.SX):
        col = x
    else:
        try:
            col = ca.SX(ca.DM(np.asarray(x, dtype=float).reshape(-1, 1)))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{name} must be a CasADi SX or numeric column") from err
    if col.shape != (n, 1):
        raise ValueError(f"{name} must have shape ({n}, 1), got {col.shape}")
    return col


def _vector3(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {x!r}")
    return a


def _nonnegative(x: float, name: str) -> float:
    x = float(x)
    if not np.isfinite(x) or x < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {x}")
    return x


def _positive(x: float, name: str) -> float:
    x = float(x)
    if not np.isfinite(x) or x <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {x}")
    return x


class PointMassLoad:
    """A point mass (kg) under gravity (m/s^2, world), a force and an error."""

    nx = 6
    nu = 3

    def __init__(self, mass: float, gravity: Any) -> None:
        """mass (kg) > 0; gravity (3,) in m/s^2, world (e.g. a Pinocchio model's)."""
        self.mass = _positive(mass, "mass")
        self.gravity = _vector3(gravity, "gravity")

    def acceleration(self, force_world: Any, error: Any = None) -> ca.SX:
        """v_dot (3, 1) [m/s^2] = f / m + g + e."""
        f = _column(force_world, 3, "force_world")
        acc = f / self.mass + ca.SX(self.gravity.reshape(3, 1))
        if error is not None:
            acc = acc + _column(error, 3, "error")
        return acc

    def dynamics(self, x: Any, force_world: Any, error: Any = None) -> ca.SX:
        """x_dot (6, 1) = [v; v_dot] for x = [p; v]."""
        x = _column(x, 6, "x")
        return ca.vertcat(x[3:6], self.acceleration(force_world, error))

    def force_for_acceleration(self, acceleration_world: Any, error: Any = None) -> ca.SX:
        """The force f (3, 1) [N] that gives the load `acceleration_world`
        (inverse of `acceleration`): f = m (a - g - e)."""
        a = _column(acceleration_world, 3, "acceleration_world") - ca.SX(self.gravity.reshape(3, 1))
        if error is not None:
            a = a - _column(error, 3, "error")
        return self.mass * a

    def function(self, name: str = "dynamics") -> ca.Function:
        """'dynamics': (x, f, e) -> x_dot; 'acceleration': (f, e) -> v_dot."""
        f, e = ca.SX.sym("f", 3), ca.SX.sym("e", 3)
        if name == "dynamics":
            x = ca.SX.sym("x", 6)
            return ca.Function("load_dynamics", [x, f, e], [self.dynamics(x, f, e)], ["x", "f", "e"], ["x_dot"])
        if name == "acceleration":
            return ca.Function("load_acceleration", [f, e], [self.acceleration(f, e)], ["f", "e"], ["v_dot"])
        raise ValueError(f"unknown function '{name}'; known: dynamics, acceleration")


class DoorHinge:
    """A door on a hinge (see the module docstring for the equations)."""

    nx = 2

    def __init__(self, inertia: float, hinge_position: Any, hinge_axis: Any, handle_position_at_zero: Any,
                 damping: float = 0.0, stiffness: float = 0.0, rest_angle: float = 0.0,
                 coulomb_torque: float = 0.0, coulomb_smoothing_velocity: float | None = None) -> None:
        self.inertia = _positive(inertia, "inertia")
        self.hinge_position = _vector3(hinge_position, "hinge_position")
        axis = _vector3(hinge_axis, "hinge_axis")
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise ValueError("hinge_axis must be nonzero")
        self.hinge_axis = axis / norm
        self.handle_position_at_zero = _vector3(handle_position_at_zero, "handle_position_at_zero")
        self.damping = _nonnegative(damping, "damping")
        self.stiffness = _nonnegative(stiffness, "stiffness")
        self.rest_angle = float(rest_angle)
        if not np.isfinite(self.rest_angle):
            raise ValueError("rest_angle must be finite")
        self.coulomb_torque = _nonnegative(coulomb_torque, "coulomb_torque")
        if self.coulomb_torque > 0.0:
            if coulomb_smoothing_velocity is None:
                raise ValueError("coulomb_smoothing_velocity (rad/s) is needed when coulomb_torque > 0")
            self.coulomb_smoothing_velocity = _positive(coulomb_smoothing_velocity, "coulomb_smoothing_velocity")
        else:
            self.coulomb_smoothing_velocity = coulomb_smoothing_velocity

    @property
    def handle_radius(self) -> float:
        """Distance (m) of the handle from the hinge axis."""
        arm = self.handle_position_at_zero - self.hinge_position
        return float(np.linalg.norm(arm - self.hinge_axis * (arm @ self.hinge_axis)))

    def handle_position(self, alpha: Any) -> ca.SX:
        """Handle position (3, 1) [m, world] at door angle alpha (rad)."""
        alpha = _column(alpha, 1, "alpha")
        o = ca.SX(self.hinge_position.reshape(3, 1))
        arm0 = ca.SX((self.handle_position_at_zero - self.hinge_position).reshape(3, 1))
        return o + ca.mtimes(rotation_axis_angle(self.hinge_axis, alpha), arm0)

    def handle_jacobian(self, alpha: Any) -> ca.SX:
        """d p_handle / d alpha (3, 1) [m/rad] = axis x (p_handle - o)."""
        arm = self.handle_position(alpha) - ca.SX(self.hinge_position.reshape(3, 1))
        return cross(ca.SX(self.hinge_axis.reshape(3, 1)), arm)

    def handle_velocity(self, alpha: Any, alpha_dot: Any) -> ca.SX:
        """Handle velocity (3, 1) [m/s, world]."""
        return self.handle_jacobian(alpha) * _column(alpha_dot, 1, "alpha_dot")

    def handle_acceleration(self, alpha: Any, alpha_dot: Any, alpha_ddot: Any) -> ca.SX:
        """Handle acceleration (3, 1) [m/s^2, world]: tangential J alpha_ddot plus
        centripetal axis x (axis x arm) alpha_dot^2."""
        J = self.handle_jacobian(alpha)
        axis = ca.SX(self.hinge_axis.reshape(3, 1))
        ad = _column(alpha_dot, 1, "alpha_dot")
        return J * _column(alpha_ddot, 1, "alpha_ddot") + cross(axis, J) * ad * ad

    def hinge_torque(self, alpha: Any, force_world: Any) -> ca.SX:
        """Torque about the hinge axis (1, 1) [N m] of a force (N, world) at the handle."""
        return ca.dot(self.handle_jacobian(alpha), _column(force_world, 3, "force_world"))

    def passive_torque(self, alpha: Any, alpha_dot: Any) -> ca.SX:
        """-d alpha_dot - k (alpha - alpha_rest) - tau_c tanh(alpha_dot / v_c) (N m)."""
        alpha, ad = _column(alpha, 1, "alpha"), _column(alpha_dot, 1, "alpha_dot")
        tau = -self.damping * ad - self.stiffness * (alpha - self.rest_angle)
        if self.coulomb_torque > 0.0:
            tau = tau - self.coulomb_torque * ca.tanh(ad / self.coulomb_smoothing_velocity)
        return tau

    def angular_acceleration(self, alpha: Any, alpha_dot: Any, force_world: Any, error: Any = None) -> ca.SX:
        """alpha_ddot (1, 1) [rad/s^2]."""
        tau = self.hinge_torque(alpha, force_world) + self.passive_torque(alpha, alpha_dot)
        if error is not None:
            tau = tau + _column(error, 1, "error")
        return tau / self.inertia

    def dynamics(self, x: Any, force_world: Any, error: Any = None) -> ca.SX:
        """x_dot (2, 1) = [alpha_dot; alpha_ddot] for x = [alpha; alpha_dot]."""
        x = _column(x, 2, "x")
        return ca.vertcat(x[1], self.angular_acceleration(x[0], x[1], force_world, error))

    def function(self, name: str = "dynamics") -> ca.Function:
        """'dynamics': (x, f, e) -> x_dot; 'handle_position': alpha -> p;
        'hinge_torque': (alpha, f) -> tau."""
        alpha, f, e = ca.SX.sym("alpha"), ca.SX.sym("f", 3), ca.SX.sym("e")
        if name == "dynamics":
            x = ca.SX.sym("x", 2)
            return ca.Function("door_dynamics", [x, f, e], [self.dynamics(x, f, e)], ["x", "f", "e"], ["x_dot"])
        if name == "handle_position":
            return ca.Function("door_handle_position", [alpha], [self.handle_position(alpha)], ["alpha"], ["p"])
        if name == "hinge_torque":
            return ca.Function("door_hinge_torque", [alpha, f], [self.hinge_torque(alpha, f)], ["alpha", "f"], ["tau"])
        raise ValueError(f"unknown function '{name}'; known: dynamics, handle_position, hinge_torque")
