"""Each experiment's table on synthetic records: the figures the paper's tables report."""

from __future__ import annotations

import numpy as np

from robot_stack.experiments import experiment


def _rows(table: str) -> dict[str, list[str]]:
    return {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip("|").split(" | ")]
                                              for line in table.splitlines() if line.startswith("| "))}


def test_load_table2_is_the_median_regret_per_task():
    records = []
    for s in range(3):
        for t in ("load_constant", "load_sin_w4"):
            records.append({"controller": "ground_truth", "task": t, "seed": s, "closed_loop_cost": 1.0 + s,
                            "duration_s": 6.0, "fell": False})
            records.append({"controller": "nominal", "task": t, "seed": s, "closed_loop_cost": 1.0 + 2 * s,
                            "duration_s": 6.0, "fell": s == 2})
    table = experiment("load-table2").table(records)
    assert table.splitlines()[0] == ("Median closed-loop cost regret vs ground truth (3 seeds, 6.0 s runs; "
                                     "runs that fell: 2 of 12)")
    rows = _rows(table)
    assert rows["controller"] == ["Task 1", "Task 4"] and rows["nominal"] == ["1.0000", "1.0000"]


def test_load_table3_has_median_and_quartiles():
    records = [{"controller": c, "task": "sin_exp_a6.00_b-8.00", "seed": s, "duration_s": 6.0, "fell": False,
                "closed_loop_cost": (1.0 if c == "ground_truth" else 1.0 + s)} for s in range(5)
               for c in ("ground_truth", "nn9")]
    rows = _rows(experiment("load-table3").table(records))
    assert rows["nn9"] == ["2.0000", "3.0000", "1.0000"]


def test_door_table_and_verdict():
    door = experiment("door-friction-human")
    records = []
    for _, task in door.TEST_TASKS:
        for s in range(3):
            records.append({"id": f"nominal__{task}__seed{s}", "controller": "nominal", "task": task, "seed": s,
                            "tracking_rmse": 0.02, "tracking_rmse_deg": np.degrees(0.02), "fell": False})
            records.append({"id": f"multitask__{task}__seed{s}", "controller": "multitask", "task": task, "seed": s,
                            "tracking_rmse": 0.01 * (s + 1), "tracking_rmse_deg": np.degrees(0.01 * (s + 1)),
                            "fell": s == 2})
    lines = door.table(records).splitlines()
    assert lines[2].startswith("| nominal (3) |")
    assert f"{np.degrees(0.02):.2f} [{np.degrees(0.01):.2f}, {np.degrees(0.03):.2f}]" in lines[3]
    verdict = door.verdict(records)
    assert "lower in 1/3 seeds" in verdict[0]
    assert verdict[-1].startswith("runs that fell: 7 of 42")


def test_door_spring_late_rates():
    spring = experiment("door-spring")
    t = np.linspace(0.0, 10.0, 101)
    k = np.stack([0.5 * t, -0.1 * t + 3.0], axis=1)
    k[t < 8.0] = 0.0                      # only the late window counts
    norm, largest = spring.late_rates(t, k, 2.0)
    assert np.isclose(largest, 0.5) and np.isclose(norm, np.hypot(0.5, 0.1))


def test_ballbot_tables():
    t4 = experiment("ballbot-table4")
    records = [{"controller": c, "seed": s, "final_ee_error": e + s * 0.001, "joint_rmse_vs_ground_truth": j,
                "fell": False} for s in range(3) for c, e, j in (("ground_truth", 0.01, 0.0), ("multitask", 0.02, 0.04))]
    rows = _rows(t4.table(records))
    assert rows["multitask"] == ["0.0210", "0.0182", "0.0400", "0 of 3"]
    assert rows["ground_truth"][:2] == ["0.0110", "0.0167"]
    sq = experiment("ballbot-sigma-q")
    records = [{"controller": "ground_truth", "task": t, "seed": 0, "joint_rmse_vs_ground_truth": 0.0,
                "final_ee_error": 0.01, "fell": False} for t in ("move_y", "arm_fold")]
    records += [{"controller": "offset", "task": t, "seed": 0, "sigma_q": q, "joint_rmse_vs_ground_truth": r,
                 "final_ee_error": 0.02, "fell": r > 0.3}
                for t, rs in (("move_y", (0.3, 0.2, 0.1)), ("arm_fold", (0.2, 0.25, 0.4)))
                for q, r in zip(sq.SIGMA_Q, rs)]
    assert sq.best_sigma_q(records) == {"offset": (1e-5, 0.225)}
    table = sq.table(records)
    assert "| arm_fold | offset | 1e-04 | 0.4000 | 0.0200 | FELL |" in table
    assert "- offset: sigma_q = 1e-05 (mean joint RMSE 0.2250)" in table


def test_load_training_seeds_spreads_the_per_seed_medians():
    records = []
    for s in range(3):
        records.append({"controller": "ground_truth", "task": "load_sin_w2", "seed": s, "closed_loop_cost": 1.0,
                        "duration_s": 6.0, "fell": False, "table": 2})
        for k in (0, 1, 2, 3, 4):   # regret k + s / 10: per training seed the median k + 0.1
            records.append({"controller": "multitask", "task": "load_sin_w2", "seed": s, "training_seed": k,
                            "closed_loop_cost": 1.0 + k + s / 10, "duration_s": 6.0, "fell": k == 4, "table": 2})
    rows = _rows(experiment("load-training-seeds").table(records))
    label = "multi-task (E = 3), Table II"
    assert rows[label] == ["load_sin_w2", "2.1000 [0.1000, 4.1000]", "0.1000 / 1.1000 / 2.1000 / 3.1000 / 4.1000", "3"]


def test_load_training_seeds_trains_each_model_once_before_the_parallel_runs():
    from robot_stack.experiments import load_training_seeds as lts
    from robot_stack.experiments.command import pilots_first
    from robot_stack.experiments.protocol import ExperimentOptions

    keys = lts.runs(ExperimentOptions(seeds=2, tasks=("load_sin_w2",)))
    assert len(keys) == 2 * (1 + 5)
    first, rest = pilots_first(keys, parallel_safe=True, parallel=True, model_of=lts.model_of)
    assert [(k.controller, k.extra.get("training_seed")) for k in first] == \
        [("ground_truth", None)] + [("multitask", k) for k in range(5)]
    assert all(k.seed == 1 for k in rest)


def test_load_table3_ablation_selects_on_the_test_task_and_on_the_training_tasks():
    """The paper's pick (lowest median regret on the test task) and the pick made on the training
    tasks differ when the variants rank differently there; each pick's test regret is reported."""
    ablation = experiment("load-table3-ablation")
    cost = {  # controller -> (test task cost, training task cost) above the ground truth's 1.0
        "multitask6_t3": (0.5, 2.0), "multitask9_t5": (1.5, 0.1), "nn9_t5_w20": (0.2, 3.0), "nn20_t15_w100": (4.0, 0.3)}
    records = []
    for s in range(3):
        for task, role, k in (("sin_exp_a6.00_b-8.00", "test", 0), ("sin_exp_a1.64_b-5.19", "training", 1)):
            records.append({"controller": "ground_truth", "task": task, "role": role, "seed": s, "duration_s": 6.0,
                            "fell": False, "closed_loop_cost": 1.0})
            for c, v in cost.items():
                records.append({"controller": c, "task": task, "role": role, "seed": s, "duration_s": 6.0,
                                "fell": False, "closed_loop_cost": 1.0 + v[k] + 0.01 * s})
    rows = _rows(ablation.table(records))
    assert rows["multitask6_t3"] == ["0.5100", "2.0100"]
    assert rows["multi-task"] == ["multitask6_t3", "0.5100", "multitask9_t5", "1.5100"]
    assert rows["neural network"] == ["nn9_t5_w20", "0.2100", "nn20_t15_w100", "4.0100"]


def test_load_table3_ablation_grid_and_names():
    from robot_stack.experiments.protocol import ExperimentOptions
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1_load import sin_exp

    ablation = experiment("load-table3-ablation")
    assert len(ablation.MULTITASK) == 6 and len(ablation.NETWORKS) == 18
    keys = ablation.runs(ExperimentOptions(seeds=2))
    assert len(keys) == 3 * 2 * (1 + 24)                      # (test + 2 training tasks) x seeds x controllers
    assert {k.extra["role"] for k in keys} == {"test", "training"}
    settings = scenario("b1_z1_load").settings()
    spec = sin_exp.learned_spec("nn20_t15_w100", settings)
    assert (spec.method, spec.size, spec.n_tasks, spec.hidden) == ("nn", 20, 15, (100, 100))
    spec = sin_exp.learned_spec("multitask9_t3", settings)
    assert (spec.method, spec.size, spec.bias, spec.n_tasks, spec.hidden) == ("multitask", 4, True, 3, None)
    default = sin_exp.learned_spec("nn9", settings)           # the table's names keep the config's sizes
    assert default.n_tasks == settings.sin_exp.nn_tasks and default.hidden == tuple(settings.sin_exp.nn_hidden)
    for bad in ("multitask9_w20", "nn9_t0", "multitask7", "nn9_t5_w20_x"):
        try:
            sin_exp.learned_spec(bad, settings)
        except ValueError:
            continue
        raise AssertionError(f"{bad!r} was accepted")
