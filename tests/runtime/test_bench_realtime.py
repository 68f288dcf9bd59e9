"""`robot-stack bench realtime`: per-run figures from the inspect report, and the summary over runs."""

import argparse

from robot_stack.bench import realtime
from .process_set import DEMO


def _run(met: bool, wbc_p99: float, wbc_miss: float, misses: int, at_start: int) -> dict:
    report = {"budgets_met": met, "machine": {"reference_work_us": 135.0},
              "nodes": [{"name": "plant", "rate_hz": 400.0, "compute_ms": {"p99": 0.7},
                         "deadline_miss_fraction": 0.0, "deadline_misses": 0},
                        {"name": "wbc", "rate_hz": 399.5, "compute_ms": {"p99": wbc_p99},
                         "deadline_miss_fraction": wbc_miss, "deadline_misses": misses}]}
    return realtime.run_summary(report, {"wbc": at_start})


def test_the_summary_counts_met_runs_and_takes_ranges_over_them_only():
    runs = [_run(True, 1.1, 0.001, 4, 4), _run(False, 2.4, 0.03, 120, 5), _run(True, 0.9, 0.003, 12, 0)]
    s = realtime.config_summary(runs)
    assert (s["runs"], s["met"]) == (3, 2)
    wbc = s["nodes_in_met_runs"]["wbc"]
    assert wbc["compute_p99_ms"] == [0.9, 1.1]        # the 2.4 ms of the failed run is left out
    assert wbc["miss_fraction_max"] == 0.003
    assert wbc["rate_hz_min"] == 399.5
    line = realtime.format_run(runs[1])
    assert "met False" in line and "(5+115)" in line   # first second + the rest


def test_no_met_run_gives_no_ranges():
    s = realtime.config_summary([_run(False, 2.4, 0.03, 120, 5)])
    assert (s["met"], s["nodes_in_met_runs"]) == (0, {})


def test_one_short_run_of_the_demo_set_is_recorded_and_summarised(tmp_path, capsys):
    args = argparse.Namespace(configs=[str(DEMO)], runs=1, duration=1.0, set=[], out=str(tmp_path), json=False)
    assert realtime.run(args) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "demo_00.rrd").is_file()
    assert "demo run 0" in out and "budgets met in" in out and "of 1 runs" in out
    for node in ("plant", "estimator", "mpc", "controller"):
        assert f"| {node} " in out


def test_a_missing_config_is_refused(tmp_path, capsys):
    args = argparse.Namespace(configs=[str(tmp_path / "nope.toml")], runs=1, duration=1.0, set=[], out=str(tmp_path),
                              json=False)
    assert realtime.run(args) == 2
    assert "no such config" in capsys.readouterr().err
