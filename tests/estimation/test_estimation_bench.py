"""`bench estimation` runs through the CLI registry and reports consistent figures (speed is not asserted)."""

import argparse
import json

from robot_stack.bench.command import BENCHMARKS
from robot_stack.bench import estimation as benchmark


def test_bench_estimation_json(capsys):
    assert BENCHMARKS["estimation"][0] == "robot_stack.bench.estimation"
    parser = argparse.ArgumentParser()
    benchmark.add_arguments(parser)
    assert benchmark.run(parser.parse_args(["--steps", "30", "--json"])) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["benchmark"] == "estimation" and report["config"]["steps"] == 30
    assert report["config"]["rate_hz"] == 1000.0 and "cpu" in report["machine"]
    for name in ("base", "acceleration", "error"):
        r = report["results"][name]
        assert 0.0 < r["median_us"] <= r["p99_us"]
