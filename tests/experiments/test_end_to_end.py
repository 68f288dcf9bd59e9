"""Every experiment end to end: one seed, 1 s runs, a few controllers and tasks, in a working
directory with the scenario fixtures' small task data and models (nothing is trained); its
records, table and report; a rerun executes nothing; an interrupted sweep resumes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot_stack.cli import main
from robot_stack.experiments import door_spring

COMMON = ["--seeds", "1", "--duration", "1"]


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]


def _check_report(out: Path, name: str, table: str) -> str:
    text = (out / f"{name}.md").read_text()
    assert text.startswith(f"# {name}\n")
    assert table.strip() in text
    assert f"- command: `robot-stack experiment {name} --seeds 1 --first-seed 0 --duration 1 " in text
    for line in ("- date: ", "- machine: ", "- commit: ", "- records: `records.jsonl`"):
        assert line in text
    return text


def _rows(table: str) -> dict[str, list[str]]:
    """First cell -> the other cells of every markdown row of `table`."""
    rows = {}
    for line in table.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows.setdefault(cells[0], cells[1:])
    return rows


def _rerun_executes_nothing(wd, capsys, args: list[str], n_records: int) -> None:
    code, again = wd.experiment(capsys, *args)
    assert code == 0 and again["executed"] == 0 and len(again["records"]) == n_records


def test_load_table2(workdir, capsys):
    wd = workdir("b1_z1_load")
    args = ["load-table2", *COMMON, "--tasks", "load_constant", "load_sin_w4", "--controllers", "nominal",
            "multitask", "--out", "res"]
    code, res = wd.experiment(capsys, *args)
    assert code == 0 and res["executed"] == 6
    recs = _records(Path("res"))
    assert [(r["task"], r["controller"]) for r in recs] == [
        (t, c) for t in ("load_constant", "load_sin_w4") for c in ("ground_truth", "nominal", "multitask")]
    assert {r["id"] for r in recs} == {f"{c}__{t}__seed0" for t in ("load_constant", "load_sin_w4")
                                       for c in ("ground_truth", "nominal", "multitask")}
    for r in recs:
        assert r["seed"] == 0 and r["duration_s"] == 1.0 and r["wall_s"] > 0 and r["fell"] is False
        assert r["settings"] == {"duration_s": 1.0, "overrides": wd.overrides,
                                 "config_hash": recs[0]["settings"]["config_hash"]}
        assert len(r["settings"]["config_hash"]) == 16 and r["commit"]
        # a learned controller's record names its model (the fixtures' multitask model), the others none
        assert (r["model_key"] is not None) == (r["controller"] == "multitask")
    rows = _rows(res["table"])
    assert rows["controller"] == ["Task 1", "Task 4"] and set(rows) == {"controller", "nominal", "multitask"}
    gt = {r["task"]: r["closed_loop_cost"] for r in recs if r["controller"] == "ground_truth"}
    nominal = {r["task"]: r["closed_loop_cost"] for r in recs if r["controller"] == "nominal"}
    assert rows["nominal"] == [f"{nominal[t] - gt[t]:.4f}" for t in ("load_constant", "load_sin_w4")]
    _check_report(Path("res"), "load-table2", res["table"])
    assert wd.trained_nothing()
    _rerun_executes_nothing(wd, capsys, args, 6)


def test_load_table3_without_training(workdir, capsys):
    wd = workdir("b1_z1_load")
    # the sin + exp models are not among the fixtures: only the controllers that need none
    args = ["load-table3", *COMMON, "--controllers", "nominal", "--out", "res"]
    code, res = wd.experiment(capsys, *args)
    assert code == 0 and res["executed"] == 2
    recs = _records(Path("res"))
    assert [(r["controller"], r["task"], r["a"], r["b"]) for r in recs] == [
        ("ground_truth", "sin_exp_a6.00_b-8.00", 6.0, -8.0), ("nominal", "sin_exp_a6.00_b-8.00", 6.0, -8.0)]
    regret = recs[1]["closed_loop_cost"] - recs[0]["closed_loop_cost"]
    assert "sin_exp_a6.00_b-8.00\n\n| controller | median | 75 % quantile | 25 % quantile |" in res["table"]
    assert _rows(res["table"])["nominal"] == [f"{regret:.4f}"] * 3
    _check_report(Path("res"), "load-table3", res["table"])
    assert not Path("out/models/b1_z1_load_sin_exp").exists()
    _rerun_executes_nothing(wd, capsys, args, 2)


def test_door_friction_human(workdir, capsys):
    wd = workdir("b1_z1_door")
    args = ["door-friction-human", *COMMON, "--tasks", "door_free", "door_human", "--controllers", "nominal",
            "multitask", "--out", "res"]
    code, res = wd.experiment(capsys, *args)
    assert code == 0 and res["executed"] == 4
    recs = _records(Path("res"))
    assert [(r["controller"], r["task"]) for r in recs] == [
        ("nominal", "door_free"), ("nominal", "door_human"), ("multitask", "door_free"), ("multitask", "door_human")]
    rows = _rows(res["table"])
    assert rows["controller (seeds)"] == ["Task 1 (0 kg, unseen)", "Human disturbance"]
    mt = {r["task"]: r["tracking_rmse_deg"] for r in recs if r["controller"] == "multitask"}
    assert rows["multi-task (1)"] == [f"{mt[t]:.2f} [{mt[t]:.2f}, {mt[t]:.2f}]" for t in ("door_free", "door_human")]
    assert "- runs that fell: 0 of 4" in res["table"]
    assert "- Task 1 (0 kg, unseen): multi-task median" in res["table"]
    text = _check_report(Path("res"), "door-friction-human", res["table"])
    assert "`fig5_friction_tracking_error.png`" in text
    for f in ("fig5_friction_tracking_error.png", "fig6_human_tracking_error.png"):
        assert (Path("res") / f).stat().st_size > 0
    assert sorted(p.name for p in (Path("res") / "traces").iterdir()) == sorted(f"{r['id']}.npz" for r in recs)
    assert wd.trained_nothing()
    _rerun_executes_nothing(wd, capsys, args, 4)


def test_door_spring_resumes_after_an_interruption(workdir, capsys, monkeypatch):
    wd = workdir("b1_z1_door")
    args = ["door-spring", *COMMON, "--out", "res"]
    calls = []
    run_one = door_spring.run_one

    def interrupted_after_the_first(key, options):
        calls.append(key.id)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return run_one(key, options)

    monkeypatch.setattr(door_spring, "run_one", interrupted_after_the_first)
    assert main(["experiment", *args, *wd.sets()]) == 130
    assert [r["id"] for r in _records(Path("res"))] == ["multitask__door_spring__seed0"]
    assert not (Path("res") / "door-spring.md").exists()
    monkeypatch.setattr(door_spring, "run_one", run_one)
    code, res = wd.experiment(capsys, *args)
    assert code == 0 and res["executed"] == 1
    recs = _records(Path("res"))
    assert [r["id"] for r in recs] == ["multitask__door_spring__seed0", "offset__door_spring__seed0"]
    assert all(r["k_rate_late"] >= r["k_rate_late_max_component"] >= 0 and r["late_s"] == 2.0 for r in recs)
    rows = _rows(res["table"])
    assert set(rows) == {"controller (seeds)", "multi-task (1)", "offset (B3) (1)"}
    assert rows["offset (B3) (1)"][0] == f"{recs[1]['k_rate_late']:.4f}"
    text = _check_report(Path("res"), "door-spring", res["table"])
    assert "`fig8_spring_parameters.png`" in text and (Path("res") / "fig8_spring_parameters.png").is_file()
    assert wd.trained_nothing()
    _rerun_executes_nothing(wd, capsys, args, 2)


def test_ballbot_table4(workdir, capsys):
    wd = workdir("ballbot")
    args = ["ballbot-table4", *COMMON, "--controllers", "nominal", "multitask", "--out", "res"]
    code, res = wd.experiment(capsys, *args)
    assert code == 0 and res["executed"] == 3
    recs = _records(Path("res"))
    assert [(r["controller"], r["task"]) for r in recs] == [
        ("ground_truth", "test_mix"), ("nominal", "test_mix"), ("multitask", "test_mix")]
    assert recs[0]["joint_rmse_vs_ground_truth"] == 0.0
    assert all(r["joint_rmse_vs_ground_truth"] > 0 for r in recs[1:])
    rows = _rows(res["table"])
    assert rows["nominal"] == [f"{recs[1]['final_ee_error']:.4f}", "0.0765",
                               f"{recs[1]['joint_rmse_vs_ground_truth']:.4f}", "0 of 1"]
    assert (Path("res") / "ground_truth" / "test_mix__seed0.npz").is_file()
    text = _check_report(Path("res"), "ballbot-table4", res["table"])
    assert "`joint_rmse_boxplot.png`" in text
    assert wd.trained_nothing()
    _rerun_executes_nothing(wd, capsys, args, 3)


def test_ballbot_sigma_q(workdir, capsys):
    wd = workdir("ballbot")
    args = ["ballbot-sigma-q", *COMMON, "--tasks", "move_y", "--controllers", "offset", "--out", "res"]
    code, res = wd.experiment(capsys, *args)
    assert code == 0 and res["executed"] == 4
    recs = _records(Path("res"))
    assert [(r["controller"], r.get("sigma_q")) for r in recs] == [
        ("ground_truth", None), ("offset", 1e-6), ("offset", 1e-5), ("offset", 1e-4)]
    assert all(r["task"] == "move_y" for r in recs)
    best = min(recs[1:], key=lambda r: r["joint_rmse_vs_ground_truth"])
    assert f"- offset: sigma_q = {best['sigma_q']:g} (mean joint RMSE" in res["table"]
    assert [line.split(" | ")[2] for line in res["table"].splitlines() if line.startswith("| move_y")] == [
        "1e-06", "1e-05", "1e-04"]
    _check_report(Path("res"), "ballbot-sigma-q", res["table"])
    assert wd.trained_nothing()
    _rerun_executes_nothing(wd, capsys, args, 4)


@pytest.mark.parametrize("bad", [["--tasks", "test_mix"], ["--controllers", "nominal"]])
def test_ballbot_sigma_q_refuses_the_test_trajectory_and_unknown_models(workdir, capsys, bad):
    wd = workdir("ballbot")
    assert main(["experiment", "ballbot-sigma-q", *bad, *wd.sets()]) == 2
    assert "ballbot-sigma-q:" in capsys.readouterr().err
