"""The sweep runner: a parallel sweep (local processes; Ray where installed) gives the records a
sequential one gives, in the sweep's order; the first run of each controller runs first; a folder
of another config is refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot_stack.experiments import records as rec
from robot_stack.experiments.command import pilots_first
from robot_stack.experiments.protocol import RunKey

ARGS = ["load-table2", "--seeds", "2", "--duration", "0.5", "--tasks", "load_sin_w2", "--controllers", "nominal",
        "multitask"]


def _comparable(out: Path) -> list[dict]:
    """The records without their wall times (a measurement, not a result)."""
    return [{k: v for k, v in json.loads(line).items() if k != "wall_s"}
            for line in (out / "records.jsonl").read_text().splitlines()]


def test_pilots_first_takes_each_controllers_first_key():
    keys = [RunKey("x", c, t, s) for t in ("a", "b") for s in (0, 1) for c in ("gt", "nominal", "multitask")]
    first, rest = pilots_first(keys, parallel_safe=True, parallel=True)
    assert [(k.controller, k.task, k.seed) for k in first] == [("gt", "a", 0), ("nominal", "a", 0), ("multitask", "a", 0)]
    assert rest == [k for k in keys if k not in first]
    assert pilots_first(keys, parallel_safe=False, parallel=True) == (keys, [])
    assert pilots_first(keys, parallel_safe=True, parallel=False) == ([], keys)


def test_rewrite_in_order_sorts_by_the_sweep(tmp_path):
    keys = [RunKey("x", c, "t", s) for s in (0, 1) for c in ("a", "b")]
    for k in reversed(keys):
        rec.append_record(tmp_path, rec.new_record(k, {"v": k.seed}, 1.0))
    rec.append_record(tmp_path, {"experiment": "x", "id": "other", "v": 9})
    rec.rewrite_in_order(tmp_path, keys)
    assert [r["id"] for r in rec.read_records(tmp_path)] == [k.id for k in keys] + ["other"]


def test_two_local_workers_give_the_sequential_records(workdir, capsys):
    wd = workdir("b1_z1_load")
    code, seq = wd.experiment(capsys, *ARGS, "--out", "seq")
    assert code == 0 and seq["executed"] == 6
    code, par = wd.experiment(capsys, *ARGS, "--out", "par", "--workers", "2")
    assert code == 0 and par["executed"] == 6
    assert _comparable(Path("par")) == _comparable(Path("seq"))
    assert wd.trained_nothing()


def test_a_folder_of_another_config_is_refused(workdir, capsys):
    wd = workdir("b1_z1_load")
    code, _ = wd.experiment(capsys, *ARGS, "--out", "res", "--seeds", "1", "--controllers", "nominal")
    assert code == 0
    code, _ = wd.experiment(capsys, *ARGS, "--out", "res", "--seeds", "1", "--controllers", "nominal",
                            "--set", "adaptation.sigma_q=0.001")
    assert code == 2   # (the message, "holds runs made with other settings", is test_command's)


@pytest.mark.slow
def test_ray_gives_the_local_records(workdir, capsys):
    pytest.importorskip("ray")
    wd = workdir("b1_z1_load")
    code, _ = wd.experiment(capsys, *ARGS, "--out", "local")
    assert code == 0
    code, res = wd.experiment(capsys, *ARGS, "--out", "ray", "--executor", "ray", "--workers", "2")
    assert code == 0 and res["executed"] == 6
    assert _comparable(Path("ray")) == _comparable(Path("local"))
