"""B1 + Z1 holds its standing posture for 5 s under a joint PD controller."""

import numpy as np
import pytest

from robot_stack.models.state_conversion import rotation_from_quat_wxyz
from sim_bridge.plant import Plant


@pytest.mark.parametrize("feedforward", [True, False])
def test_b1_z1_stands_for_five_seconds_under_joint_pd(standing_controller, feedforward):
    plant = Plant("b1_z1_stand")
    control = standing_controller(plant, feedforward=feedforward)
    home = plant.scene_config.table("robot").table("home")
    out = plant.step(0.0)
    heights, tilts, accel_world = [], [], []
    for k in range(1, 5001):
        s = out["sensors"]  # noisy encoders, as a real controller would see them
        out = plant.step(k * plant.dt, {"tau": control(s)})
        q = out["ground_truth"]["q_pin"]
        heights.append(q[2])
        tilts.append(np.linalg.norm(q[3:6]))  # quat_xyzw vector part ~ half the tilt angle
        R = rotation_from_quat_wxyz(out["sensors"]["imu_quat_wxyz"])
        accel_world.append(R @ out["sensors"]["imu_accel_body"])
    heights = np.array(heights)
    nominal = home.vector("base_pos")[2]
    # with gravity feedforward the base stays within 5 mm of where the feet touch (the soft
    # contacts sink ~4 mm under 61 kg); a bare PD adds its static error (about 2 cm at Kp 800)
    assert abs(heights[-1] - nominal) < (0.005 if feedforward else 0.025)
    assert np.ptp(heights[1000:]) < 0.002               # and then holds within 2 mm for 4 s
    assert max(tilts) < 0.05
    # standing still, the accelerometer reads the specific force -g = (0, 0, 9.81)
    np.testing.assert_allclose(np.mean(accel_world[1000:], axis=0), -plant.model.opt.gravity, atol=0.02)
    assert plant.data.ncon >= 4                          # on its four feet
    assert abs(float(out["ground_truth"]["stamp"]) - 5.0) < 1e-9
