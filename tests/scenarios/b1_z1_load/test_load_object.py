"""The load object (load_object.py): the load-carrying OCP's dynamics against a hand computation
(numpy) at a random point, and the ground-truth error models against the tasks' disturbances."""

import casadi as ca
import numpy as np
import pytest

from robot_stack.scenarios import scenario
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.rigid_body import RigidBody
from robot_stack.scenarios.b1_z1_load import load_object as lo
from robot_stack.scenarios.b1_z1_load.load_object import ground_truth_model
from ..ocp_support import parameter_vector


def _settings():
    return scenario("b1_z1_load").settings()


def _random_body(rng) -> RigidBody:
    a = rng.normal(size=(3, 3))
    return RigidBody(mass=50.0 + 20.0 * rng.random(), inertia=a @ a.T + np.eye(3))


def _dynamics_function(ocp):
    return ca.Function("f", [ocp.x, ocp.u, ocp.p], [ocp.dynamics()])


def _hand_dynamics(x, u, feet, c, body, m, g, e):
    p_b, v_b, w = x[0:3], x[6:9], x[9:12]
    p_o, v_o = x[12:15], x[15:18]
    f_ee = u[12:15]
    com = p_b + c
    force = -f_ee.copy()
    torque = np.cross(p_o - com, -f_ee)
    for i in range(4):
        fi = u[3 * i: 3 * i + 3]
        force += fi
        torque += np.cross(feet[3 * i: 3 * i + 3] - com, fi)
    grav = np.array([0.0, 0.0, -g])
    acc_o = f_ee / m + grav
    acc_o[2] += e
    return np.concatenate([v_b, w, force / body.mass + grav, np.linalg.solve(body.inertia, torque), v_o, acc_o])


def test_dynamics_match_hand_computation_with_a_sinusoidal_error():
    rng = np.random.default_rng(3)
    body = _random_body(rng)
    model, k_true = ground_truth_model("load_sin_w2", 1.0)   # e = 3 sin(4 pi z)
    ocp = lo.build_ocp(_settings(), body, model)
    f = _dynamics_function(ocp)
    x, u = rng.normal(size=lo.NX), np.concatenate([20.0 * rng.normal(size=lo.NU), np.zeros(2)])
    feet, c, k = rng.normal(size=12), 0.1 * rng.normal(size=3), rng.normal(size=2)
    p = parameter_vector(ocp, {"feet": feet, "com_offset": c, "K": k})
    got = np.array(f(x, u, p)).reshape(-1)
    z = x[14]
    e = k[0] * np.sin(2 * np.pi * 2.0 * z) + k[1] * np.cos(2 * np.pi * 2.0 * z)
    want = _hand_dynamics(x, u, feet, c, body, 1.0, 9.81, e)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_nominal_model_at_rest_is_an_equilibrium():
    """Feet under the CoM carrying the static share and f_ee = m g: zero acceleration."""
    body = RigidBody(60.0, np.diag([1.0, 2.0, 2.5]))
    model, k = nominal_model(lo.INPUT_NAMES, lo.OUTPUT_NAMES)
    ocp = lo.build_ocp(_settings(), body, model)
    f = _dynamics_function(ocp)
    g, m = 9.81, 1.0
    x = np.zeros(lo.NX)
    x[2] = 0.5
    x[12:15] = [0.5, 0.0, 0.5 + 0.3]           # load in front of the base
    u = np.zeros(ocp.nu)
    u[14] = m * g                               # gripper holds the load
    feet = np.array([[0.3, -0.2, 0.0], [0.3, 0.2, 0.0], [-0.3, -0.2, 0.0], [-0.3, 0.2, 0.0]])
    # the load's weight at x = 0.5 shifts the support: solve for the vertical shares
    A = np.vstack([np.ones(4), feet[:, 1], feet[:, 0]])
    b = np.array([(body.mass + m) * g, 0.0, m * g * 0.5])
    fz = np.linalg.lstsq(A, b, rcond=None)[0]
    u[2:12:3] = fz
    p = parameter_vector(ocp, {"feet": feet.reshape(-1), "com_offset": np.zeros(3), "K": k})
    xdot = np.array(f(x, u, p)).reshape(-1)
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)


def test_ground_truth_model_reproduces_the_task_disturbance():
    model, k = ground_truth_model("load_sin_w6", 1.0)
    z = np.linspace(0.5, 1.0, 7).reshape(-1, 1)
    phi = model.components[0].features.numpy(z)
    np.testing.assert_allclose(phi @ k, 3.0 * np.sin(2 * np.pi * 6.0 * z[:, 0]), atol=1e-12)
    model, k = ground_truth_model("load_constant", 2.0)
    np.testing.assert_allclose(k, [-0.8])


def test_ground_truth_model_of_the_sin_exp_task_equals_the_plant_force():
    """Against sim_bridge's own LoadForceSineExp.force, with a height offset, numpy and CasADi."""
    from sim_bridge.disturbances import LoadForceSineExp

    over = {"disturbances": [{"type": "load_force_sine_exp", "amplitude": 4.0, "exp_gain": -5.0,
                              "frequency": -3.0, "exponent": [1.0, 0.5], "height_offset": 0.2}]}
    mass = 1.5
    model, k = ground_truth_model("load_sin_exp", mass, over)
    assert model.input_names == ["load_z", "load_vz"]
    force = LoadForceSineExp.force
    plant_like = type("P", (), {"amplitude": 4.0, "exp_gain": -5.0, "frequency": -3.0, "exponent": [1.0, 0.5]})()
    rng = np.random.default_rng(0)
    z = np.column_stack([rng.uniform(0.5, 1.0, 9), rng.uniform(-0.3, 0.3, 9)])
    want = np.array([force(plant_like, zi - 0.2, vi) for zi, vi in z]) / mass
    np.testing.assert_allclose(model.components[0].features.numpy(z) @ k, want, rtol=1e-12, atol=1e-12)
    zs = ca.SX.sym("z", 2, 1)
    f = ca.Function("e", [zs], [model.casadi_mean(zs, ca.DM(k))])
    np.testing.assert_allclose([float(f(zi)) for zi in z], want, rtol=1e-12, atol=1e-12)


def test_ground_truth_refuses_an_unrepresentable_task():
    with pytest.raises(ValueError, match="door_human_pulses"):
        ground_truth_model("door_human", 1.0)
