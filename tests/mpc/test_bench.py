"""`robot-stack bench mpc --quick --json` runs and prints well-formed records."""

from __future__ import annotations

import argparse
import json

from robot_stack.bench import mpc as bench_mpc
from robot_stack.bench.command import BENCHMARKS
from robot_stack.mpc.hpipm_libraries import unavailable_reason

# 'hpipm-ocp' rows appear where its libraries run (robot-stack setup hpipm), else they are skipped
HPIPM_OCP = unavailable_reason() is None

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
        "--set", "bench.quick.warmup_steps=1", "--set", "solver.codegen.codegen=false", "--no-scenarios",
    ])
    assert bench_mpc.run(args) == 0
    captured = capsys.readouterr()
    records = json.loads(captured.out)
    assert "machine:" in captured.err and "config:" in captured.err
    assert all(REQUIRED <= set(r) for r in records)
    seen = {(r["problem"], r["solver"], r["phase"]) for r in records}
    assert "hpipm-ocp:" in captured.err
    for problem in ("load_object", "structured"):
        for qp in ("rti-hpipm", "rti-proxqp") + (("rti-hpipm-ocp",) if HPIPM_OCP else ()):
            for phase in ("preparation", "feedback", "total"):
                assert (problem, qp, phase) in seen
        assert (problem, "ipopt", "total") in seen and (problem, "sqpmethod", "total") in seen
    structured = next(r for r in records if r["problem"] == "structured")
    assert (structured["nx"], structured["nu"], structured["ng"]) == (32, 33, 16)
    assert all(r["failures"] == 0 for r in records)
    assert all(0 < r["median_ms"] <= r["p99_ms"] for r in records)


def _run_json(argv, capsys) -> tuple[list[dict], str]:
    parser = argparse.ArgumentParser()
    bench_mpc.add_arguments(parser)
    assert bench_mpc.run(parser.parse_args(argv)) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_quick_scenarios_smoke(capsys):
    """The load and door OCPs of the scenarios, every QP back-end, N = 15 in --quick."""
    records, err = _run_json([
        "--quick", "--json", "--set", "bench.quick.problems=[]", "--set", "bench.quick.rti_steps=2",
        "--set", "bench.quick.warmup_steps=1", "--set", "solver.codegen.codegen=false"], capsys)
    assert "scenario b1_z1_load: solver" in err and "scenario b1_z1_door: solver" in err
    qps = ("rti-hpipm", "rti-proxqp") + (("rti-hpipm-ocp",) if HPIPM_OCP else ())
    seen = {(r["problem"], r["N"], r["solver"], r["phase"]) for r in records}
    for problem in bench_mpc.SCENARIO_PROBLEMS:
        for qp in qps:
            for phase in ("preparation", "feedback", "total"):
                assert (problem, 15, qp, phase) in seen
    assert all(r["solver"].startswith("rti-") for r in records)          # no NLP solvers here
    assert all(r["failures"] == 0 and r["N"] == 15 for r in records)
    assert {r["qp_backend"] for r in records if r["solver"] == "rti-hpipm-ocp"} <= {"hpipm-ocp"}
    load = next(r for r in records if r["problem"] == "b1_z1_load")
    assert (load["nx"], load["nu"]) == (18, 17) and load["hpipm_mode"] == "speed_abs"


def test_plan_puts_hpipm_ocp_beside_hpipm():
    from robot_stack.config import Config, repo_configs_dir

    cfg = Config.load(repo_configs_dir() / bench_mpc.DEFAULT_CONFIG)
    plan = bench_mpc._bench_plan(cfg, quick=False)
    assert plan["qp_solvers"][:2] == ["hpipm", "hpipm-ocp"]
    assert plan["scenarios"] == ["b1_z1_load", "b1_z1_door"] and plan["scenario_sizes"] == [15, 20]
    assert bench_mpc._bench_plan(cfg, quick=True)["scenario_sizes"] == [15]
