"""Each disturbance applied in the plant equals its formula at the recorded state."""

import math

import numpy as np
import pytest

from sim_bridge.plant import Plant
from sim_bridge.tasks import load_task

LOAD_NOISE_OFF = {k: 0.0 for k in ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v",
                                   "object_q", "object_v")}


def _run(plant, steps, make_controller, every=1):
    """Hold the home posture (standing PD) so the load moves smoothly; record ground truth."""
    control = make_controller(plant)
    rows = []
    out = plant.step(0.0)
    for k in range(1, steps + 1):
        s = out["sensors"]
        tau = control(s)
        # a slow arm motion so that the load height sweeps a range
        tau[plant.joint_names.index("joint2")] += 8.0 * math.sin(2 * math.pi * 1.0 * k * plant.dt)
        out = plant.step(k * plant.dt * every, {"tau": tau})
        rows.append(out["ground_truth"])
    return rows


@pytest.mark.parametrize("task, formula", [
    ("load_constant", lambda d, z, zd: d["value"] + 0 * z),
    ("load_sin_w2", lambda d, z, zd: d["amplitude"] * np.sin(2 * np.pi * d["frequency"] * z)),
    ("load_sin_exp", lambda d, z, zd: d["amplitude"] * np.sin(-2 * np.pi * d["frequency"] * z)
                                      + d["exp_gain"] * np.exp(d["exponent"][0] * z + d["exponent"][1] * zd)),
])
def test_load_force_equals_its_formula(task, formula, standing_controller):
    plant = Plant(task, noise=LOAD_NOISE_OFF)
    cfg = plant.task.disturbance_tables()[0].to_dict()
    rows = _run(plant, 400, standing_controller)
    z = np.array([r["object_q"][2] for r in rows]) - cfg.get("height_offset", 0.0)
    zd = np.array([r["object_v"][2] for r in rows])
    f = np.array([r["disturbance"][0] for r in rows])
    np.testing.assert_allclose(f, formula(cfg, z, zd), rtol=1e-12, atol=1e-12)
    assert np.ptp(z) > 0.01  # the state actually moved
    # and it is what MuJoCo applies to the load (world z, at its CoM)
    load = plant.model.body("load").id
    np.testing.assert_array_equal(plant.data.xfrc_applied[load], [0, 0, f[-1], 0, 0, 0])


def test_load_force_moves_the_load_like_newton_says(standing_controller):
    """A +20 N constant force on the load changes the PD-held robot's sag as a static force would."""
    ups = []
    for value in (0.0, 20.0):
        plant = Plant("load_constant", noise=LOAD_NOISE_OFF,
                      disturbances=[{"type": "load_force_constant", "value": value}])
        rows = _run(plant, 1500, standing_controller)
        ups.append(rows[-1]["object_q"][2])
    assert ups[1] > ups[0] + 1e-3


def test_door_human_pulses_are_seeded_and_rate_independent(standing_controller):
    # the task's pulses, made frequent so that a short run sees several
    table = load_task("door_human").disturbance_tables()[0].to_dict() | {"rate": 4.0, "start_time": 0.1}

    def schedule(seed, every):
        plant = Plant("door_human", seed=seed, disturbances=[table])
        control = standing_controller(plant)
        dist = plant.disturbances[0]
        torques, times = [], []
        out = plant.step(0.0)
        dof = plant.model.jnt_dofadr[plant.model.joint("door_hinge").id]
        for k in range(1, 2000 // every + 1):
            out = plant.step(k * plant.dt * every, {"tau": control(out["sensors"])})
            torques.append(out["ground_truth"]["disturbance"][0])
            assert plant.data.qfrc_applied[dof] == torques[-1]  # what MuJoCo applies on the hinge
            times.append(float(out["ground_truth"]["stamp"]))
        return dist, np.array(times), np.array(torques)

    d1, t1, f1 = schedule(3, 1)
    d2, t2, f2 = schedule(3, 5)
    d3, _, f3 = schedule(4, 1)
    assert len(d1.pulses) >= 3
    # same pulses whatever the caller's rate; another seed, other pulses
    assert [(p.start, p.duration, p.force) for p in d2.pulses] == [(p.start, p.duration, p.force) for p in d1.pulses[:len(d2.pulses)]]
    assert [p.start for p in d3.pulses] != [p.start for p in d1.pulses]
    # formula: half-sine pulse times the lever
    expected = np.zeros_like(t1)
    for p in d1.pulses:
        inside = (t1 >= p.start) & (t1 < p.start + p.duration)
        expected[inside] = p.force * np.sin(np.pi * (t1[inside] - p.start) / p.duration) * d1.lever
    np.testing.assert_allclose(f1, expected, atol=1e-12)
    assert np.abs(f1).max() > 5.0
    lo, hi = table["force"]
    assert all(lo <= abs(p.force) <= hi for p in d1.pulses)
    assert all(table["duration"][0] <= p.duration <= table["duration"][1] for p in d1.pulses)
    assert all(p.start >= table["start_time"] for p in d1.pulses)
    assert all(a.start + a.duration <= b.start for a, b in zip(d1.pulses, d1.pulses[1:]))  # one at a time
