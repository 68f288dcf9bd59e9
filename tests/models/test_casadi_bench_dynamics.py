"""`robot-stack bench dynamics` runs end to end (tiny call counts) and its
compiled functions agree with Pinocchio."""

from __future__ import annotations

import argparse
import json

from robot_stack.bench import dynamics


def test_bench_dynamics_json(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    parser = argparse.ArgumentParser()
    dynamics.add_arguments(parser)
    args = parser.parse_args(["--json", "--cpu", "-1", "--set", 'bench.robots=["spherical_chain"]',
                              "--set", "bench.calls=20", "--set", "bench.warmup=2", "--set", "bench.vm_calls=5"])
    assert dynamics.run(args) == 0
    report = json.loads(capsys.readouterr().out)
    (build,) = report["builds"]
    assert build["robot"] == "spherical_chain" and not build["cached"]
    assert build["library"].startswith(str(tmp_path))
    assert all(err < 1e-9 for err in build["max_rel_error_vs_pinocchio"].values())
    impls = {(r["function"], r["impl"]) for r in report["records"]}
    assert ("aba", "casadi codegen") in impls and ("aba", "pinocchio (Python)") in impls
    assert all(r["p99_us"] >= r["median_us"] > 0 for r in report["records"])


def test_bench_dynamics_missing_compiler(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    parser = argparse.ArgumentParser()
    dynamics.add_arguments(parser)
    args = parser.parse_args(["--cpu", "-1", "--set", 'bench.robots=["spherical_chain"]',
                              "--set", "bench.compiler=no_such_cc"])
    assert dynamics.run(args) == 2
    assert "no_such_cc" in capsys.readouterr().out


def test_bench_dynamics_unknown_robot(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    parser = argparse.ArgumentParser()
    dynamics.add_arguments(parser)
    args = parser.parse_args(["--cpu", "-1", "--set", 'bench.robots=["nope"]'])
    assert dynamics.run(args) == 2
    assert "bench.robots" in capsys.readouterr().out
