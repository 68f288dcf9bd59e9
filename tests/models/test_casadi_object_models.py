"""Object models against closed forms."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robot_stack.models.object_models import DoorHinge, PointMassLoad

GRAVITY = np.array([0.0, 0.0, -9.81])


def _num(x) -> np.ndarray:
    return np.array(ca.evalf(x), dtype=float).squeeze()


def test_point_mass_acceleration_and_inverse():
    load = PointMassLoad(1.5, GRAVITY)
    f, e = np.array([3.0, -1.5, 20.0]), np.array([0.1, 0.2, -0.3])
    expected = f / 1.5 + GRAVITY + e
    np.testing.assert_allclose(_num(load.acceleration(f, e)), expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(_num(load.force_for_acceleration(expected, e)), f, rtol=0, atol=1e-13)
    x = np.array([1.0, 2.0, 3.0, -0.5, 0.25, 4.0])
    xdot = load.function("dynamics")(x, f, e)
    np.testing.assert_allclose(np.array(xdot).squeeze(), np.concatenate([x[3:], expected]), atol=1e-14)


def test_point_mass_hover_force_cancels_gravity():
    load = PointMassLoad(2.0, GRAVITY)
    np.testing.assert_allclose(_num(load.acceleration(-2.0 * GRAVITY)), np.zeros(3), atol=1e-14)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_point_mass_rejects_bad_mass(bad):
    with pytest.raises(ValueError, match="mass"):
        PointMassLoad(bad, GRAVITY)


def _door(**kw) -> DoorHinge:
    # hinge axis z through (1, 2, 0); handle 0.8 m from the axis at height 1 m
    return DoorHinge(inertia=3.0, hinge_position=(1.0, 2.0, 0.0), hinge_axis=(0.0, 0.0, 2.0),
                     handle_position_at_zero=(1.8, 2.0, 1.0), **kw)


def test_door_handle_on_circle_and_torque_closed_form():
    door = _door()
    assert door.handle_radius == pytest.approx(0.8)
    r = 0.8
    for alpha in (-1.0, 0.0, 0.3, 2.5):
        p = _num(door.handle_position(alpha))
        np.testing.assert_allclose(p, [1.0 + r * np.cos(alpha), 2.0 + r * np.sin(alpha), 1.0], atol=1e-14)
        f = np.array([4.0, -3.0, 7.0])
        tau = float(_num(door.hinge_torque(alpha, f)))
        assert tau == pytest.approx(r * (-np.sin(alpha) * f[0] + np.cos(alpha) * f[1]), abs=1e-13)


def test_door_handle_jacobian_velocity_acceleration_match_derivatives():
    door = _door()
    a, ad, add = ca.SX.sym("a"), ca.SX.sym("ad"), ca.SX.sym("add")
    p = door.handle_position(a)
    vel = ca.jacobian(p, a) * ad
    acc = ca.jacobian(vel, a) * ad + ca.jacobian(vel, ad) * add
    f = ca.Function("f", [a, ad, add], [door.handle_velocity(a, ad) - vel, door.handle_acceleration(a, ad, add) - acc])
    for values in [(0.3, 1.2, -0.4), (-2.0, -0.7, 3.0)]:
        for out in f(*values):
            np.testing.assert_allclose(np.array(out).squeeze(), 0.0, atol=1e-13)


def test_door_passive_torques_closed_form():
    door = _door(damping=2.0, stiffness=5.0, rest_angle=0.1, coulomb_torque=1.5, coulomb_smoothing_velocity=0.05)
    alpha, alpha_dot = 0.4, -0.3
    f = np.array([1.0, 2.0, 0.0])
    expected_tau = (0.8 * (-np.sin(alpha) * f[0] + np.cos(alpha) * f[1])
                    - 2.0 * alpha_dot - 5.0 * (alpha - 0.1) - 1.5 * np.tanh(alpha_dot / 0.05) + 0.25)
    xdot = np.array(door.function("dynamics")([alpha, alpha_dot], f, 0.25)).squeeze()
    np.testing.assert_allclose(xdot, [alpha_dot, expected_tau / 3.0], atol=1e-13)


def test_door_defaults_are_frictionless():
    door = _door()
    xdot = np.array(door.function("dynamics")([0.7, 1.3], np.zeros(3), 0.0)).squeeze()
    np.testing.assert_allclose(xdot, [1.3, 0.0], atol=1e-15)


def test_door_free_decay_matches_damped_oscillator():
    """Integrating the door's ODE (no force) reproduces the closed-form
    underdamped decay alpha(t) = e^{-zeta w t}(A cos w_d t + B sin w_d t)."""
    inertia, damping, stiffness = 3.0, 1.2, 12.0
    door = _door(damping=damping, stiffness=stiffness)
    x, u, e = ca.SX.sym("x", 2), ca.SX.sym("f", 3), ca.SX.sym("e")
    integ = ca.integrator("door", "cvodes", {"x": x, "p": ca.vertcat(u, e), "ode": door.dynamics(x, u, e)},
                          0.0, np.linspace(0, 3, 7)[1:], {"abstol": 1e-12, "reltol": 1e-12})
    alpha0, rate0 = 0.5, 0.0
    traj = np.array(integ(x0=[alpha0, rate0], p=np.zeros(4))["xf"])[0]
    wn = np.sqrt(stiffness / inertia)
    zeta = damping / (2 * np.sqrt(stiffness * inertia))
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0, 3, 7)[1:]
    expected = np.exp(-zeta * wn * t) * (alpha0 * np.cos(wd * t) + (zeta * wn * alpha0 / wd) * np.sin(wd * t))
    np.testing.assert_allclose(traj, expected, atol=1e-8)


@pytest.mark.parametrize("kw, match", [
    (dict(inertia=0.0), "inertia"),
    (dict(damping=-1.0), "damping"),
    (dict(stiffness=-1.0), "stiffness"),
    (dict(coulomb_torque=-0.1), "coulomb_torque"),
    (dict(coulomb_torque=1.0), "coulomb_smoothing_velocity"),
    (dict(hinge_axis=(0.0, 0.0, 0.0)), "hinge_axis"),
])
def test_door_rejects_bad_parameters(kw, match):
    args = dict(inertia=3.0, hinge_position=(0, 0, 0), hinge_axis=(0, 0, 1), handle_position_at_zero=(1, 0, 1))
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        DoorHinge(**args)


def test_object_inputs_are_shape_checked():
    with pytest.raises(ValueError, match="force_world"):
        PointMassLoad(1.0, GRAVITY).acceleration(np.zeros(2))
    with pytest.raises(ValueError, match="x"):
        _door().dynamics(np.zeros(3), np.zeros(3))
