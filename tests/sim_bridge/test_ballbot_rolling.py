"""The ballbot's ball rolls without slipping under actuation."""

import mujoco
import numpy as np

from sim_bridge.plant import Plant

SLIP_LIMIT = 1e-3  # m/s


def test_ball_rolls_without_slip_under_motor_torque():
    plant = Plant("ballbot_nominal")
    m, d = plant.model, plant.data
    r = plant.map.radius
    ball = m.body("ball").id
    tau_max = np.array([1.5, -2.0, 0.5, 0.0, 0.0, 0.0])  # ball motors (base frame) [N m], arm idle
    ramp_time = 0.05  # s; a torque step would load the soft contact impulsively
    plant.step(0.0, {"tau": np.zeros(6)})
    worst_contact, worst_nominal, top_speed = 0.0, 0.0, 0.0
    vel = np.zeros(6)
    for k in range(1, 401):  # 0.4 s, before the unbalanced base falls far
        t = k * plant.dt
        plant.step(t, {"tau": tau_max * min(1.0, t / ramp_time)})
        assert d.ncon == 1
        # (omega, v) of the ball, world orientation, at its centre
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, ball, vel, 0)
        centre = d.xpos[ball]
        # the ball's material point at MuJoCo's contact point, and at the nominal r below the centre
        v_contact = vel[3:6] + np.cross(vel[0:3], d.contact[0].pos - centre)
        v_nominal = vel[3:6] + np.cross(vel[0:3], [0.0, 0.0, -r])
        worst_contact = max(worst_contact, np.linalg.norm(v_contact[0:2]))
        worst_nominal = max(worst_nominal, np.linalg.norm(v_nominal[0:2]))
        top_speed = max(top_speed, np.linalg.norm(vel[3:5]))
    assert top_speed > 1.0, "the test must actually roll the ball"
    assert worst_contact < SLIP_LIMIT
    assert worst_nominal < SLIP_LIMIT
    assert abs(d.qpos[2] - r) < 1e-4  # the ball stays on the floor, barely sinking
