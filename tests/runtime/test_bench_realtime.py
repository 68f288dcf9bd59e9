"""`robot-stack bench realtime`: per-run figures from the inspect report, the summary over runs, the
host disturbance beside a run, the whole set's CPU."""

import argparse
import json
import os
import time

import pytest

from robot_stack.bench import realtime
from robot_stack.bench.host_disturbance import DisturbancePattern, disturb
from robot_stack.config import ConfigError
from robot_stack.runtime.process_cpu import cpu_between, thread_cpu_ns
from .process_set import DEMO


def _args(tmp_path, **kw) -> argparse.Namespace:
    base = dict(configs=[str(DEMO)], runs=1, duration=1.0, set=[], out=str(tmp_path), json=False, disturb=None,
                jitter_s=0.0)
    base.update(kw)
    return argparse.Namespace(**base)


def _run(met: bool, wbc_p99: float, wbc_miss: float, misses: int, at_start: int) -> dict:
    report = {"budgets_met": met, "machine": {"reference_work_us": 135.0},
              "nodes": [{"name": "plant", "rate_hz": 400.0, "compute_ms": {"p50": 0.5, "p99": 0.7},
                         "deadline_miss_fraction": 0.0, "deadline_misses": 0},
                        {"name": "wbc", "rate_hz": 399.5, "compute_ms": {"p50": 0.4, "p99": wbc_p99},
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
    assert realtime.run(_args(tmp_path)) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "demo_00.rrd").is_file()
    assert "demo run 0" in out and "budgets met in" in out and "of 1 runs" in out
    for node in ("plant", "estimator", "mpc", "controller"):
        assert f"| {node} " in out


def test_a_disturbed_run_with_json_reports_the_set_cpu_the_jitter_and_the_pattern(tmp_path, capsys):
    pattern = tmp_path / "pattern.toml"
    pattern.write_text("priority = 90\nburst_ms = 1.0\nburst_period_ms = 10.0\nstall_ms = 5.0\n"
                       "stall_period_s = 0.5\ncpus = []\n")
    assert realtime.run(_args(tmp_path, json=True, disturb=str(pattern), jitter_s=0.2)) == 0
    out = capsys.readouterr().out
    assert "host disturbance beside each run: SCHED_FIFO 90" in out
    result = json.loads(out.strip().splitlines()[-1])
    run = result["runs"][str(DEMO)][0]
    assert run["disturbance"]["stall_period_s"] == 0.5 and result["disturbance"]["burst_ms"] == 1.0
    # every thread of every process: more than the control threads' own CPU, less than the machine
    loops = sum(n["loop_cpu"]["core_share"] for n in run["nodes"].values())
    assert loops < run["set_cpu_cores"] < os.cpu_count()
    assert set(run["set_cpu_cores_by_process"]) == {"_launcher", "plant", "estimator", "mpc", "controller"}
    for when in ("jitter_before", "jitter_after"):
        assert set(run[when]) == {str(c) for c in sorted(os.sched_getaffinity(0))}
        assert all(0.0 <= v["late_percent"] <= 100.0 for v in run[when].values())
    assert {"rate_hz", "misses", "compute_p99_ms", "loop_cpu", "tick_cpu"} <= set(run["nodes"]["plant"])
    assert run["nodes"]["plant"]["tick_cpu"]["p50_ms"] <= run["nodes"]["plant"]["loop_cpu"]["p50_ms"]


def test_the_disturbance_runs_its_pattern_on_every_cpu_and_ends_in_time():
    pattern = DisturbancePattern(priority=90, burst_ms=1.0, burst_period_ms=10.0, stall_ms=20.0,
                                 stall_period_s=0.1)
    t0 = time.monotonic()
    child = os.fork()
    if child == 0:   # in a child: its scheduling policy and affinity change
        os._exit(min(disturb(pattern, 0.3), 255))
    _, status = os.waitpid(child, 0)
    wall = time.monotonic() - t0
    bursts = os.waitstatus_to_exitcode(status)
    assert 20 <= bursts <= 31          # one per 10 ms period over 0.3 s (stalls make a few late)
    assert wall < 1.0


def test_a_bad_disturbance_pattern_is_a_config_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("priority = 90\nburst_ms = 12.0\nburst_period_ms = 10.0\nstall_ms = 1.0\nstall_period_s = 1.0\n")
    with pytest.raises(ConfigError, match="burst_ms"):
        DisturbancePattern.load(bad)
    bad.write_text("priority = 90\nburst_ms = 1.0\nburst_period_ms = 10.0\nstal_ms = 1.0\nstall_period_s = 1.0\n")
    with pytest.raises(ConfigError, match="stal_ms"):
        DisturbancePattern.load(bad)


def test_process_cpu_counts_every_thread():
    import threading

    release, done = threading.Event(), threading.Event()

    def busy() -> None:
        end = time.thread_time() + 0.05
        while time.thread_time() < end:
            pass

    def worker() -> None:
        busy()
        done.set()
        release.wait(5.0)   # alive until sampled: an ended thread's time is not in /proc (cpu_between)

    before = thread_cpu_ns(os.getpid())
    t = threading.Thread(target=worker)
    t.start()
    busy()
    done.wait(5.0)
    spent = cpu_between(before, thread_cpu_ns(os.getpid()))
    release.set()
    t.join()
    assert spent >= 0.095              # both threads' 50 ms
    assert thread_cpu_ns(2 ** 22 + 12345) == {}   # no such process


def test_a_missing_config_is_refused(tmp_path, capsys):
    assert realtime.run(_args(tmp_path, configs=[str(tmp_path / "nope.toml")])) == 2
    assert "no such config" in capsys.readouterr().err
