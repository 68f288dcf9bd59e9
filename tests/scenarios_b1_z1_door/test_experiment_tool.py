"""tools/b1_z1_door_experiment.py: the protocol's task set, the table and the verdict on synthetic results."""

import importlib.util
from pathlib import Path

import numpy as np

TOOL = Path(__file__).resolve().parents[2] / "tools" / "b1_z1_door_experiment.py"


def _tool():
    spec = importlib.util.spec_from_file_location("b1_z1_door_experiment", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_task_set_is_the_papers():
    tool = _tool()
    from robot_stack.scenarios.b1_z1_door.closed_loop import scenario_config

    training = set(scenario_config().get("training_tasks", type=list))
    friction = [t for _, t in tool.FRICTION_TASKS]
    assert len(friction) == 6
    assert len([t for t in friction if t not in training]) == 4      # four unseen levels
    assert training - set(friction) == {"door_human"}                  # + one human run
    assert tool.HUMAN_TASK[1] == "door_human"


def test_table_and_verdict_on_synthetic_runs():
    tool = _tool()
    runs = {}
    for _, task in tool.TEST_TASKS:
        for s in range(3):
            runs[f"nominal|{task}|{s}"] = {"tracking_rmse": 0.02, "tracking_rmse_deg": np.degrees(0.02), "fell": False}
            runs[f"multitask|{task}|{s}"] = {"tracking_rmse": 0.01 * (s + 1), "tracking_rmse_deg": np.degrees(0.01 * (s + 1)),
                                             "fell": s == 2}
    results = {"runs": runs, "traces": {}}
    text = tool.table(results, ["nominal", "multitask"], 3)
    lines = text.splitlines()
    assert len(lines) == 4 and lines[2].startswith("| nominal (3) |")
    assert f"{np.degrees(0.02):.2f} [{np.degrees(0.01):.2f}, {np.degrees(0.03):.2f}]" in lines[3]
    verdict = tool.verdict(results, 3)
    assert "lower in 1/3 seeds" in verdict[0]
    assert verdict[-1].startswith("runs that fell: 7 of 42")
