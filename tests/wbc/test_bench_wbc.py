"""`robot-stack bench wbc` runs and reports both configurations (no timing assertions)."""

from __future__ import annotations

import argparse
import json

from robot_stack.bench import wbc as bench_wbc
from robot_stack.bench.command import BENCHMARKS


def test_bench_wbc_json_small(capsys):
    assert BENCHMARKS["wbc"][0] == "robot_stack.bench.wbc"
    parser = argparse.ArgumentParser()
    bench_wbc.add_arguments(parser)
    assert bench_wbc.run(parser.parse_args(["--ticks", "40", "--json"])) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["benchmark"] == "wbc" and "cpu" in data["machine"] and data["config"]["ticks"] == 40
    on, off = data["results"]
    assert on["self_collision"] is True and off["self_collision"] is False
    assert on["n_in"] == off["n_in"] + 6
    for r in (on, off):
        assert r["ticks"] == 40 and r["qp_solves"] == 40 and not r["fell"]
        for key in ("pinocchio", "build", "solve", "step"):
            assert 0.0 < r[key]["median_us"] <= r[key]["p99_us"]
