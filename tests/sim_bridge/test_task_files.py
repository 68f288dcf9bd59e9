"""Every task file in configs/tasks/ loads, builds its plant and steps."""

import numpy as np
import pytest

from sim_bridge.plant import Plant
from sim_bridge.tasks import task_names


def test_the_paper_tasks_exist():
    names = set(task_names())
    assert {"load_constant", "load_sin_w2", "load_sin_w4", "load_sin_w6", "load_sin_exp", "door_free",
            "door_friction_1p6kg", "door_friction_5p35kg", "door_friction_7p11kg", "door_human", "door_spring",
            "ballbot_nominal", "ballbot_perturbed", "b1_z1_stand"} <= names


@pytest.mark.parametrize("name", task_names())
def test_task_builds_and_steps(name):
    plant = Plant(name)
    plant.step(0.0, {"tau": np.zeros(len(plant.input_names))})
    out = plant.step(0.02)
    assert float(out["sensors"]["stamp"]) == pytest.approx(0.02)
    assert all(np.all(np.isfinite(v)) for v in out["ground_truth"].values())


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in task_names() if not n.startswith("ballbot")])
def test_b1_z1_task_runs_ten_seconds_standing(name, standing_controller):
    plant = Plant(name)
    control = standing_controller(plant)
    out = plant.step(0.0)
    for k in range(1, 10001):
        out = plant.step(k * plant.dt, {"tau": control(out["sensors"])})
    q = out["ground_truth"]["q_pin"]
    standing_height = plant.scene_config.table("robot").table("home").vector("base_pos")[2]
    assert abs(q[2] - standing_height) < 0.03 and np.linalg.norm(q[3:6]) < 0.1
