"""`robot-stack bench wbc` runs and reports both configurations (no timing assertions)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_wbc_json_small():
    out = subprocess.run([sys.executable, "-m", "robot_stack", "bench", "wbc", "--ticks", "40", "--json"],
                         capture_output=True, text=True, check=True, timeout=300)
    data = json.loads(out.stdout)
    assert data["benchmark"] == "wbc" and "cpu" in data["machine"]
    on, off = data["results"]
    assert on["self_collision"] is True and off["self_collision"] is False
    assert on["n_in"] == off["n_in"] + 6
    for r in (on, off):
        assert r["ticks"] == 40 and r["qp_solves"] == 40 and not r["fell"]
        for key in ("pinocchio", "build", "solve", "step"):
            assert 0.0 < r[key]["median_us"] <= r[key]["p99_us"]
