"""The plant node: timing, zero-order hold, sensor noise, ground truth."""

import mujoco
import numpy as np
import pytest

from robot_stack.models.state_conversion import rotation_from_quat_wxyz
from sim_bridge.plant import Plant

B1_CHANNELS = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")


def test_time_grid_and_zero_order_hold():
    plant = Plant("b1_z1_stand", noise={c: 0.0 for c in B1_CHANNELS})
    out = plant.step(2.0)  # the clock anchors at the first call
    assert float(out["sensors"]["stamp"]) == 2.0
    tau = np.linspace(-5.0, 5.0, 19)
    plant.step(2.0, {"tau": tau})
    out = plant.step(2.0105)  # 10 substeps of 1 ms (t rounds down to the grid)
    assert float(out["sensors"]["stamp"]) == pytest.approx(2.010)
    assert plant._steps == 10
    np.testing.assert_allclose(out["ground_truth"]["tau_applied"], tau)  # held through the interval
    # joint torques go to the actuators by name
    m = plant.model
    for name, value in zip(plant.joint_names, tau):
        assert plant.data.ctrl[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)] == value


def test_commands_are_clipped_at_the_urdf_effort_limits():
    plant = Plant("b1_z1_stand")
    plant.step(0.0, {"tau": np.full(19, 1000.0)})
    out = plant.step(0.001)
    limits = {"FR_calf_joint": 140.0, "FR_hip_joint": 91.0035, "joint2": 60.0, "joint1": 30.0}
    for name, limit in limits.items():
        assert out["ground_truth"]["tau_applied"][plant.input_names.index(name)] == pytest.approx(limit)
    with pytest.raises(ValueError, match="unknown plant inputs"):
        plant.step(0.002, {"torque": np.zeros(19)})


def test_noise_free_sensors_equal_ground_truth():
    plant = Plant("load_sin_w2", noise={c: 0.0 for c in B1_CHANNELS + ("object_q", "object_v")})
    plant.step(0.0)
    for k in range(1, 50):
        out = plant.step(k * plant.dt)
    s, g = out["sensors"], out["ground_truth"]
    q, v = g["q_pin"], g["v_pin"]
    np.testing.assert_allclose(s["joint_q"], q[7:], atol=1e-15)
    np.testing.assert_allclose(s["joint_v"], v[6:], atol=1e-15)
    # IMU frame = base frame: orientation and body angular velocity
    np.testing.assert_allclose(s["imu_quat_wxyz"][[1, 2, 3, 0]] * np.sign(s["imu_quat_wxyz"][0] * q[6]), q[3:7], atol=1e-12)
    np.testing.assert_allclose(s["imu_gyro_body"], v[3:6], atol=1e-12)
    np.testing.assert_allclose(s["object_q"], g["object_q"])


def test_accelerometer_reads_zero_in_free_fall():
    plant = Plant("b1_z1_stand", noise={c: 0.0 for c in B1_CHANNELS})
    q = plant.outputs()["ground_truth"]["q_pin"]
    q[2] = 5.0  # high in the air: nothing but gravity acts ...
    for name, value in (("joint2", 0.3), ("joint3", -0.3), ("jointGripper", -0.3)):
        q[7 + plant.joint_names.index(name)] = value  # ... once the arm is off its joint stops
    plant.reset(q=q)
    plant.step(0.0)
    out = plant.step(0.05)
    np.testing.assert_allclose(out["sensors"]["imu_accel_body"], 0.0, atol=1e-9)


def test_noise_is_seeded_and_has_the_configured_spread():
    def samples(seed):
        plant = Plant("b1_z1_stand", seed=seed)
        plant.step(0.0)
        return np.array([plant.outputs()["sensors"]["joint_v"] for _ in range(400)])

    a, b, c = samples(1), samples(1), samples(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    sigma = Plant("b1_z1_stand").task.noise_table().number("joint_v")
    assert np.std(a - a.mean(axis=0)) == pytest.approx(sigma, rel=0.05)


@pytest.mark.parametrize("task", ["b1_z1_stand", "load_sin_exp", "door_human", "ballbot_perturbed"])
def test_outputs_match_the_io_spec(task):
    plant = Plant(task)
    spec = plant.io_spec()
    plant.step(0.0, {"tau": np.zeros(spec["inputs"]["tau"][0])})
    out = plant.step(0.003)
    for group in ("sensors", "ground_truth"):
        assert set(out[group]) == set(spec[group])
        for key, (shape, _unit) in spec[group].items():
            assert out[group][key].shape == shape, (group, key)
            assert np.all(np.isfinite(out[group][key]))
    assert set(spec["sensors"]) - {"stamp"} == set(plant.sensor_channels())
