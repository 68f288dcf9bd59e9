"""door-stop and door-stop-selection: their sweeps, per-run overrides, tables and the selection rule
(on constructed records: no run)."""

from __future__ import annotations

import json

import pytest

from robot_stack.experiments import door_stop, door_stop_selection
from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey


def _record(experiment, controller, task, seed, **figures):
    base = {"model_key": None, "tracking_rmse_deg": 1.0, "max_angle_deg": 26.0, "door_stop_deg": 28.78,
            "door_stop_violations": 0, "door_stop_violation_max_deg": 0.0, "door_stop_impacts": 0,
            "rti_ms_median": 2.0, "rti_ms_p99": 4.0, "fell": False, "mpc_failures": 0, "wbc_fallback_ticks": 0}
    extra = {"level": figures.pop("level")} if "level" in figures else {}
    return rec.new_record(RunKey(experiment, controller, task, seed, extra), {**base, **figures}, 1.0)


def test_door_stop_sweep_and_the_switching_run():
    keys = door_stop.runs(ExperimentOptions(seeds=2))
    assert len(keys) == len(door_stop.CONTROLLERS) * len(door_stop.TASKS) * 2
    switch = next(k for k in keys if k.task == "door_box_switch" and k.controller == "multitask_cautious_inflated")
    overrides, duration = door_stop.run_overrides(switch, ExperimentOptions(duration_s=5.0, overrides=("ocp.N=20",)))
    assert overrides[0] == "mpc.door_stop.enabled=true" and overrides[-1] == "ocp.N=20"
    assert f"mpc.cautious.inflation_level={door_stop.INFLATION_LEVEL}" in overrides
    assert f"reference.points={json.dumps(door_stop.SWITCH_POINTS)}" in overrides
    assert duration == door_stop.SWITCH_DURATION_S
    plain = next(k for k in keys if k.task == "door_free" and k.controller == "nominal")
    assert door_stop.run_overrides(plain, ExperimentOptions(duration_s=5.0)) == (["mpc.door_stop.enabled=true"], 5.0)
    assert door_stop.scenario_controller("multitask_cautious_inflated")[0] == "multitask_cautious"


def test_selection_runs_on_the_training_tasks_only():
    keys = door_stop_selection.runs(ExperimentOptions(seeds=2))
    assert {k.task for k in keys} == {"door_friction_1p6kg", "door_friction_5p35kg", "door_human"}
    assert sorted({k.extra["level"] for k in keys}) == list(door_stop_selection.LEVELS)
    with pytest.raises(ValueError):
        door_stop_selection.runs(ExperimentOptions(tasks=("door_free",)))


def test_selection_rule_fewest_violations_then_rmse():
    name = door_stop_selection.NAME
    records = []
    for seed in (0, 1):
        for task in ("door_friction_1p6kg", "door_human"):
            records += [
                _record(name, "multitask_cautious", task, seed, level=0.8, door_stop_violations=3,
                        door_stop_violation_max_deg=0.4, tracking_rmse_deg=0.5, error_var_median=1.0),
                _record(name, "multitask_cautious", task, seed, level=0.9, tracking_rmse_deg=0.9, error_var_median=2.0),
                _record(name, "multitask_cautious", task, seed, level=0.99, tracking_rmse_deg=0.8,
                        error_var_median=3.0 + seed),
            ]
    c = door_stop_selection.choice(records)
    assert c["level"] == 0.99 and c["constant_variance"] == pytest.approx(3.5)
    assert dict((lv, t) for lv, t, _ in c["per_level"]) == {0.8: 12, 0.9: 0, 0.99: 0}
    text = door_stop_selection.table(records)
    assert "chosen: level 0.99 (beta 2.326)" in text and "| level 0.8 (2) | 6 (2/2), 0.40; 0 | 6 (2/2), 0.40; 0 |" in text


def test_violation_cell_sums_over_seeds():
    rs = [_record("door-stop", "multitask", "door_free", 0, door_stop_violations=2, door_stop_violation_max_deg=0.1,
                  door_stop_impacts=1),
          _record("door-stop", "multitask", "door_free", 1, door_stop_violations=0, door_stop_impacts=0),
          _record("door-stop", "multitask", "door_free", 2, door_stop_violations=5, door_stop_violation_max_deg=0.3,
                  door_stop_impacts=2)]
    assert door_stop.violation_cell(rs) == "7 (2/3), 0.30; 3"
    assert door_stop.violation_cell([]) == "-"
    text = door_stop.table(rs)
    assert "| multi-task (3) | 7 (2/3), 0.30; 3 |" in text
