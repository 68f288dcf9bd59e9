"""The paper's claim in closed loop, in the default test run: a multi-task error model, trained here
on the training tasks' data, adapts online and brings the closed-loop cost near the ground-truth
MPC's, far below the nominal MPC's (load Task 2, three noise realizations).

Regret is J(controller) - J(ground_truth), J the closed-loop cost of paper Eq. 11 summed over
the run. The training data are the small committed collections of the scenario fixtures (3 s
per training task under the nominal MPC); the model is trained in this test (models_dir points
to an empty folder), with the scenario's own training settings.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from robot_stack.scenarios import RunOptions, scenario

FIXTURE_TASKS = Path(__file__).resolve().parents[1] / "fixtures" / "b1_z1_load" / "out" / "tasks"
DURATION_S = 4.0      # two set-point changes of the load's height reference (at 1.0 s and 3.5 s)


@pytest.fixture(scope="module")
def costs(tmp_path_factory):
    root = tmp_path_factory.mktemp("claim")
    shutil.copytree(FIXTURE_TASKS, root / "out" / "tasks")
    overrides = [f'models_dir="{root / "out" / "models"}"', f'tasks_dir="{root / "out" / "tasks" / "b1_z1_load"}"']
    sc = scenario("b1_z1_load")
    out = {}
    for seed in (0, 1, 2):
        for controller in ("ground_truth", "nominal", "multitask"):
            s = sc.run(RunOptions(controller=controller, task="load_sin_w2", seed=seed, duration_s=DURATION_S,
                                  overrides=overrides, quiet=True, plots=str(root / "plots"))).summary
            assert not s["fell"] and s["mpc_failures"] == 0, (controller, seed)
            out[controller, seed] = s["closed_loop_cost"]
    assert (root / "out" / "models" / "multitask_seed0.json").is_file()   # trained here, training seed 0
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_multitask_regret_is_at_most_half_the_nominal_regret(costs, seed):
    nominal = costs["nominal", seed] - costs["ground_truth", seed]
    multitask = costs["multitask", seed] - costs["ground_truth", seed]
    assert nominal > 0.05                      # the task's disturbance costs the nominal MPC
    assert multitask <= 0.5 * nominal, (multitask, nominal)
