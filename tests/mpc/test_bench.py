"""`robot-stack bench mpc --quick --json` runs and prints well-formed records."""

from __future__ import annotations

import argparse
import json

from robot_stack.bench import mpc as bench_mpc
from robot_stack.bench.command import BENCHMARKS

REQUIRED = {"problem", "nx", "nu", "N", "solver", "phase", "median_ms", "p99_ms"}


def test_bench_mpc_is_registered():
    assert BENCHMARKS["mpc"][0] == "robot_stack.bench.mpc"


def test_quick_json_smoke(capsys):
    parser = argparse.ArgumentParser()
    bench_mpc.add_arguments(parser)
    args = parser.parse_args([
        "--quick", "--json",
        "--set", "bench.quick.problems=['load_object', 'structured']",
        "--set", "bench.quick.sizes=[4]", "--set", "bench.quick.rti_steps=3", "--set", "bench.quick.nlp_steps=1",
        "--set", "bench.quick.warmup_steps=1", "--set", "solver.codegen.codegen=false",
    ])
    assert bench_mpc.run(args) == 0
    captured = capsys.readouterr()
    records = json.loads(captured.out)
    assert "machine:" in captured.err and "config:" in captured.err
    assert all(REQUIRED <= set(r) for r in records)
    seen = {(r["problem"], r["solver"], r["phase"]) for r in records}
    for problem in ("load_object", "structured"):
        for qp in ("rti-hpipm", "rti-proxqp"):
            for phase in ("preparation", "feedback", "total"):
                assert (problem, qp, phase) in seen
        assert (problem, "ipopt", "total") in seen and (problem, "sqpmethod", "total") in seen
    structured = next(r for r in records if r["problem"] == "structured")
    assert (structured["nx"], structured["nu"], structured["ng"]) == (32, 33, 16)
    assert all(r["failures"] == 0 for r in records)
    assert all(0 < r["median_ms"] <= r["p99_ms"] for r in records)
