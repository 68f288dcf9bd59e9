"""`robot-stack experiment`: the list, option errors (exit 2, naming what is known), the records
file (appended whole, resumed, other settings refused) and the run keys of each experiment."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot_stack.cli import main
from robot_stack.experiments import EXPERIMENTS, experiment
from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey

NAMES = ["load-table2", "load-table3", "load-table3-ablation", "load-training-seeds", "door-friction-human", "door-spring", "door-stop-selection",
         "door-stop", "ballbot-table4", "ballbot-sigma-q"]


def test_list_names_every_experiment(capsys):
    assert main(["experiment", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == NAMES
    assert main(["experiment", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == NAMES and all(r["summary"] and r["default_seeds"] >= 1 for r in rows)


def test_every_module_has_the_interface():
    for name in EXPERIMENTS:
        mod = experiment(name)
        assert mod.NAME == name and mod.__doc__ and mod.DEFAULT_SEEDS >= 1
        for fn in ("runs", "run_one", "table"):
            assert callable(getattr(mod, fn)), (name, fn)


@pytest.mark.parametrize("args, message", [
    (["nonsense"], ("unknown experiment 'nonsense'; known experiments: list, load-table2, load-table3, load-table3-ablation, load-training-seeds, "
                    "door-friction-human, door-spring, door-stop-selection, door-stop, ballbot-table4, ballbot-sigma-q")),
    (["load-table2", "--seeds", "0"], "--seeds must be >= 1"),
    (["load-table2", "--duration", "-1"], "--duration must be > 0"),
    (["load-table2", "--controllers", "bogus"], "unknown controller 'bogus'; choose from nominal, singletask@load_constant"),
    (["door-friction-human", "--tasks", "door_nowhere"], "unknown task 'door_nowhere'"),
    (["load-table2", "--set", "no_equals_sign"], "is not of the form KEY=VALUE"),
])
def test_bad_names_and_options_exit_2(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["experiment", *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "docs").exists()


def test_records_from_other_settings_are_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    key = RunKey("door-spring", "multitask", "door_spring", 0)
    rec.append_record(tmp_path / "res", {**rec.new_record(key, {}, 1.0),
                                         "settings": {"duration_s": 3.0, "overrides": []}})
    assert main(["experiment", "door-spring", "--out", "res"]) == 2
    assert "holds runs made with other settings" in capsys.readouterr().err


def test_records_file_appends_whole_lines_and_skips_a_cut_one(tmp_path):
    keys = [RunKey("x", c, "t", s, {"q": 1e-5} if c == "b" else {}) for c in ("a", "b") for s in (0, 1)]
    rec.append_record(tmp_path, rec.new_record(keys[0], {"j": 1.5}, 0.25))
    with open(tmp_path / rec.RECORDS_FILE, "a", encoding="utf-8") as f:
        f.write('{"experiment": "x", "id": "a__t__se')          # a write cut by an interruption
    assert [r["id"] for r in rec.read_records(tmp_path)] == ["a__t__seed0"]
    rec.append_record(tmp_path, rec.new_record(keys[2], {"j": 2.0}, 0.5))
    assert (tmp_path / rec.RECORDS_FILE).read_text().count("\n") == 2   # the cut line is gone
    records = rec.read_records(tmp_path)
    assert [r["id"] for r in records] == ["a__t__seed0", "b__t__seed0__q=1e-05"]
    assert records[1] == {"experiment": "x", "controller": "b", "task": "t", "seed": 0, "q": 1e-5,
                          "id": "b__t__seed0__q=1e-05", "j": 2.0, "wall_s": 0.5}
    assert rec.pending(keys, records) == [keys[1], keys[3]]
    assert rec.read_records(tmp_path / "missing") == []


def test_statistics_and_markdown():
    assert rec.median([3.0, None, 1.0, float("nan"), 2.0]) == 2.0
    assert rec.median_range([0.3, 0.1, 0.2]) == "0.20 [0.10, 0.30]" and rec.median_range([]) == "-"
    assert rec.quantile([0.0, 1.0, 2.0, 3.0, 4.0], 0.25) == 1.0
    assert rec.fmt(None) == "-" and rec.fmt(float("nan")) == "-" and rec.fmt(0.12345) == "0.1235"
    assert rec.markdown_table(["a", "b"], [[1, "x"]]) == "| a | b |\n|---|---|\n| 1 | x |"
    assert rec.ordered(["c", "a", "z", "a"], ["a", "b", "c", "a"]) == ["a", "c", "z"]


def _options(**kw) -> ExperimentOptions:
    return ExperimentOptions(**{"seeds": 2, "first_seed": 3, "out": Path("."), **kw})


def test_run_keys_follow_the_old_protocols():
    t2 = experiment("load-table2").runs(_options(controllers=("multitask", "nominal")))
    assert [(k.task, k.seed, k.controller) for k in t2[:3]] == [
        ("load_constant", 3, "ground_truth"), ("load_constant", 3, "nominal"), ("load_constant", 3, "multitask")]
    assert len(t2) == 4 * 2 * 3 and {k.task for k in t2} == {"load_constant", "load_sin_w2", "load_sin_w6",
                                                              "load_sin_w4"}
    t3 = experiment("load-table3").runs(_options())
    assert [k.controller for k in t3[:6]] == ["ground_truth", "nominal", "multitask6", "multitask9", "nn9", "nn20"]
    assert t3[0].extra == {"a": 6.0, "b": -8.0} and {k.seed for k in t3} == {3, 4}
    door = experiment("door-friction-human").runs(_options())
    assert len(door) == 3 * 7 * 2 and [k.controller for k in door[::14]] == ["nominal", "multitask", "offset"]
    spring = experiment("door-spring").runs(_options())
    assert [(k.controller, k.task, k.seed) for k in spring] == [
        ("multitask", "door_spring", 3), ("multitask", "door_spring", 4), ("offset", "door_spring", 3),
        ("offset", "door_spring", 4)]
    t4 = experiment("ballbot-table4").runs(_options())
    assert [k.controller for k in t4[:5]] == ["ground_truth", "nominal", "offset", "singletask", "multitask"]
    assert {k.task for k in t4} == {"test_mix"}
    sq = experiment("ballbot-sigma-q").runs(_options(seeds=1, first_seed=0))
    assert len(sq) == 2 * (1 + 3 * 3) and sq[0].controller == "ground_truth" and sq[0].task == "move_y"
    assert [k.extra["sigma_q"] for k in sq[1:4]] == [1e-6, 1e-5, 1e-4]
    assert len({k.id for k in sq}) == len(sq)


def test_door_task_set_is_the_papers():
    from robot_stack.scenarios import scenario

    door = experiment("door-friction-human")
    training = set(scenario("b1_z1_door").config().get("training_tasks", type=list))
    friction = [t for _, t in door.FRICTION_TASKS]
    assert len(friction) == 6
    assert len([t for t in friction if t not in training]) == 4      # four unseen levels
    assert training - set(friction) == {"door_human"}                  # + one human run
    assert door.HUMAN_TASK[1] == "door_human"
