"""`robot-stack bench jitter`: the lateness loop and its summary."""

import json

import numpy as np
import pytest

from robot_stack.bench.jitter import lateness_summary, tick_lateness
from robot_stack.cli import main


def test_lateness_summary_against_hand_computed_values():
    late = np.array([0.0, 0.1e-3, 0.2e-3, 0.6e-3, 2.0e-3])
    s = lateness_summary(late, late_ms=0.5)
    assert s["ticks"] == 5 and s["p50_ms"] == pytest.approx(0.2) and s["max_ms"] == pytest.approx(2.0)
    assert s["late_percent"] == pytest.approx(40.0)            # 0.6 and 2.0 ms
    assert s["p99_ms"] == pytest.approx(np.percentile([0, 0.1, 0.2, 0.6, 2.0], 99))


def test_the_loop_ticks_at_its_rate_and_is_never_early():
    late = tick_lateness(rate_hz=500.0, duration_s=0.1, work_s=1e-5, spin_s=5e-5)
    assert late.size == 50
    assert np.all(late >= 0.0)   # sleep_until never returns before the deadline


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError):
        tick_lateness(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(SystemExit):
        main(["bench", "jitter", "--cpus", "999", "--duration", "0.05"])


def test_the_cli_prints_one_row_per_cpu_as_json(capsys):
    assert main(["bench", "jitter", "--cpus", "0", "--duration", "0.1", "--policy", "other", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["cpu"] for r in out["cpus"]] == [0] and out["cpus"][0]["ticks"] == 100
    assert out["cpus"][0]["p50_ms"] >= 0.0
