"""End to end: an LQR designed on the Pinocchio ballbot model balances the MuJoCo plant.

This ties the controller model, its input map B(q) and the state conversion to the plant:
a sign or frame error anywhere makes the closed loop fall.
"""

import numpy as np
import pinocchio as pin
import scipy.linalg

from robot_stack.models import robot
from robot_stack.models.robots import ballbot_input_map
from sim_bridge.plant import Plant


def _linearize(model, radius, eps=1e-6):
    data = model.createData()
    nq, nv = model.nq, model.nv
    n_u = 6

    def f(x, u):
        q, v = x[:nq], x[nq:]
        tau = ballbot_input_map(model, data, q, radius) @ u
        return np.concatenate([v, pin.aba(model, data, q, v, tau)])

    x0, u0 = np.zeros(nq + nv), np.zeros(n_u)
    A = np.column_stack([(f(x0 + eps * e, u0) - f(x0 - eps * e, u0)) / (2 * eps) for e in np.eye(nq + nv)])
    B = np.column_stack([(f(x0, u0 + eps * e) - f(x0, u0 - eps * e)) / (2 * eps) for e in np.eye(n_u)])
    return A, B


def test_lqr_from_the_pinocchio_model_balances_the_plant():
    plant = Plant("ballbot_nominal", noise={k: 0.0 for k in ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body",
                                                             "joint_q", "joint_v", "ball_xy", "ball_vel_xy")})
    model = robot("ballbot")
    A, B = _linearize(model, plant.map.radius)
    Q = np.diag([10, 10, 1, 100, 100, 10, 10, 10] + [1] * 8)
    R = np.eye(6)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)

    q0 = np.zeros(8)
    q0[3], q0[4] = np.deg2rad(3.0), np.deg2rad(-2.0)  # pitch, roll
    plant.reset(q=q0)
    out = plant.step(0.0)
    data = model.createData()
    tilts, positions, com_offsets = [], [], []
    for k in range(1, 3001):
        g = out["ground_truth"]
        u = -K @ np.concatenate([g["q_pin"], g["v_pin"]])
        out = plant.step(k * plant.dt, {"tau": u})
        q = out["ground_truth"]["q_pin"]
        tilts.append(np.hypot(q[3], q[4]))
        positions.append(np.hypot(q[0], q[1]))
        com = pin.centerOfMass(model, data, q)
        com_offsets.append(np.hypot(com[0] - q[0], com[1] - q[1]))  # CoM over the ball centre?
    # The upright pose is not an equilibrium (the arm and the base CoM sit forward): the loop
    # settles leaning ~2 deg with the whole-body CoM over the ball centre.
    assert max(tilts) < np.deg2rad(6.0)
    assert com_offsets[0] > 0.02                        # it started off balance ...
    assert np.mean(com_offsets[-500:]) < 0.003          # ... and ends balanced
    assert max(positions) < 0.5
