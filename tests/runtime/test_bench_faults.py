"""`robot-stack bench faults`: the figures and the verdict of a row on constructed recordings,
and one bounded real-time run of the door set whose WBC process is killed: the plant's joint
drivers hold and the B1 stays standing."""

from __future__ import annotations

import json
import os
import sys
import time
from collections import defaultdict

import numpy as np
import pytest

from robot_stack.bench import faults as fb
from robot_stack.runtime.inspect_recording import RecordingData

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOOR = os.path.join(ROOT, "configs", "launch", "b1_z1_door.toml")
# the nominal MPC: these runs need no trained model (a fresh clone has none)
NOMINAL = ["--set", 'nodes.mpc.params.controller="nominal"', "--set", 'nodes.wbc.params.controller="nominal"']
ROW = {f.name: f for f in fb.faults()}
T0 = 1000.0          # the set's t0 (monotonic)
FAULT_S = 4.0        # the fault, s after t0


def _series(wall, value) -> dict:
    return {"wall_time": np.asarray(wall, float), "value": np.asarray(value, float)}


def _spec() -> dict:
    from robot_stack.runtime.launch_config import load_launch_config

    return load_launch_config(DOOR).to_dict()


def _data(node: str, noticed_after_s: float | None, stopping: bool = False, *, hold_at: float | None = 4.006,
          z_low: float = 0.52, lost_rows: int = 0, contact: bool = False, fallback_at: float | None = None) -> RecordingData:
    """A recording of a door run with `node` lost at FAULT_S: 400 Hz ticks from 0 to 10 s."""
    d = RecordingData()
    d.logs = defaultdict(list)
    if noticed_after_s is not None:
        then = "stopping the set" if stopping else "the others continue on their fallbacks"
        d.logs["/launch/events"].append(("ERROR", f"node {node} (pid 42) failed: liveliness token vanished (process "
                                                  f"died); noticed at monotonic {T0 + FAULT_S + noticed_after_s:.6f}; "
                                                  f"{then}"))
    wall = np.arange(0, 10.0, 0.0025) + 1e-4
    z = np.where(wall > FAULT_S, z_low, 0.528)
    d.scalars["/nodes/plant/scalars/base_z"] = _series(wall, z)
    d.scalars["/nodes/plant/scalars/body_contact"] = _series(wall, (wall > 6.0) & contact)
    d.scalars["/nodes/plant/scalars/hold_active"] = _series(wall, np.zeros_like(wall) if hold_at is None
                                                            else wall >= hold_at)
    fb_wall = fallback_at if fallback_at is not None else 99.0
    d.scalars["/nodes/wbc/scalars/estimate_hold_active"] = _series(wall, (wall >= fb_wall) & (wall < fb_wall + 0.05))
    d.scalars["/nodes/wbc/scalars/fallback_ticks"] = _series(wall, 7.0 + np.maximum(0, np.floor((wall - fb_wall) / 0.0025) + 1))
    for n in ("plant", "estimator", "mpc", "wbc"):
        if n == node:
            continue
        d.scalars[f"/nodes/{n}/timing/compute_ms"] = _series(wall, np.ones_like(wall))
        d.documents[f"/nodes/{n}/summary"] = json.dumps({"ticks": wall.size + (lost_rows if n == "plant" else 0)})
    return d


def _run(exit_code: int | None = 1) -> dict:
    return {"ready": {"t0": T0}, "fault_monotonic": T0 + FAULT_S, "exit_code": exit_code}


def test_the_rows_cover_kill_and_stop_of_every_node_then_the_injected_faults():
    assert [f.name for f in fb.faults()] == ["kill-estimator", "kill-mpc", "kill-wbc", "kill-plant",
                                             "stop-estimator", "stop-mpc", "stop-wbc", "stop-plant",
                                             "loss-10pct", "delay-5ms", "duplicate", "reorder", "nan-sensors",
                                             "nan-estimate", "nan-plan", "nan-tau", "malformed-sensors",
                                             "malformed-estimate", "malformed-plan", "malformed-tau", "malformed-all",
                                             "wrong-version-sensors", "wrong-version-estimate", "wrong-version-plan",
                                             "wrong-version-tau", "wrong-version-all",
                                             "hog-cpu0", "hog-cpu1", "kill-launcher"]


def test_detection_is_the_launchers_noticed_time_of_that_node():
    events = [("INFO", "started"), ("ERROR", "node mpc (pid 7) failed: x; noticed at monotonic 12.5; the others continue"),
              ("ERROR", "node wbc (pid 8) failed: liveliness token vanished; noticed at monotonic 13.25; stopping the set")]
    assert fb.detection_time(events, "wbc") == 13.25
    assert fb.detection_time(events, "mpc") == 12.5
    assert fb.detection_time(events, "plant") is None


def test_fallback_time_is_the_first_tick_after_the_fault_at_1_or_above_the_counter_at_the_fault():
    s = _series([3.9, 4.0, 4.01, 4.02], [0, 1, 0, 1])
    assert fb.fallback_time(s, 4.0, False) == 4.02     # a 1 at the fault's own tick does not count
    c = _series([3.9, 4.0, 4.01, 4.02], [5, 5, 5, 6])
    assert fb.fallback_time(c, 3.95, True) == 4.02
    assert fb.fallback_time(_series([3.9, 4.1], [0, 0]), 4.0, False) is None
    assert fb.fallback_time(None, 4.0, False) is None


def test_base_drop_is_the_lowest_height_after_the_fault_below_the_height_at_it():
    s = _series([3.0, 3.99, 4.01, 5.0, 6.0], [0.60, 0.528, 0.52, 0.50, 0.527])
    drop, low = fb.base_drop(s, 4.0)
    assert drop == pytest.approx(0.028) and low == 0.50
    assert fb.base_drop(_series([3.0, 3.5], [0.5, 0.5]), 4.0) == (None, None)   # nothing after the fault


def test_a_kill_of_the_wbc_passes_with_its_figures_and_fails_on_each_threshold():
    spec, row = _spec(), ROW["kill-wbc"]
    r = fb.evaluate(row, _run(), _data("wbc", 0.004), spec)
    assert r["pass"], r["failures"]
    assert r["detect_ms"] == pytest.approx(4.0, abs=1e-3)
    assert r["fallback_node"] == "plant" and r["fallback_ms"] == pytest.approx(7.6, abs=1e-3)   # the tick at 4.0076 s
    assert r["base_drop_cm"] == pytest.approx(0.8) and r["fell"] is False
    assert r["rows_lost"] == {"plant": 0, "estimator": 0, "mpc": 0}
    cases = [
        (_data("wbc", 0.15), "detection 150.0 ms > 100 ms"),
        (_data("wbc", None), "no detection"),
        (_data("wbc", 0.004, hold_at=4.015), "plant fallback at 15.1 ms > 9.0 ms (detection + 2 periods)"),
        (_data("wbc", 0.004, hold_at=None), "plant: no fallback"),
        (_data("wbc", 0.004, z_low=0.47), "base drop 5.8 cm > 5 cm"),
        (_data("wbc", 0.004, contact=True), "fell"),
        (_data("wbc", 0.004, lost_rows=3), "plant: 3 telemetry rows lost"),
        (_data("wbc", 0.004, stopping=True), "the set did not run to the end"),
    ]
    for data, failure in cases:
        r = fb.evaluate(row, _run(), data, spec)
        assert not r["pass"] and failure in r["failures"], (failure, r["failures"])


def test_lost_estimator_mpc_and_plant_rows():
    spec = _spec()
    r = fb.evaluate(ROW["kill-mpc"], _run(), _data("mpc", 0.004, hold_at=None, fallback_at=4.0075), spec)
    assert r["pass"] and r["fallback_ms"] == pytest.approx(7.6, abs=1e-3), r["failures"]
    r = fb.evaluate(ROW["kill-estimator"], _run(), _data("estimator", 0.004, hold_at=4.06, z_low=0.505,
                                                         fallback_at=4.0075), spec)
    assert not r["pass"] and r["failures"] == ["base drop 2.3 cm > 2 cm"]      # 2 cm unless the WBC is lost
    assert r["plant_hold_ms"] == pytest.approx(60.1, abs=1e-3)
    r = fb.evaluate(ROW["kill-plant"], _run(), _data("plant", 0.002, stopping=True, hold_at=None), spec)
    assert r["pass"] and r["fallback_node"] is None, r["failures"]
    r = fb.evaluate(ROW["kill-plant"], _run(), _data("plant", 0.002, hold_at=None), spec)
    assert r["failures"] == ["the set did not stop"]


def test_an_undetected_stop_is_judged_on_the_dependants_own_staleness_bound():
    spec, row = _spec(), ROW["stop-wbc"]
    # the plant's hold delay: 2 periods of 1/400 s after the last command, one plant period of
    # quantisation, then 2 plant periods
    r = fb.evaluate(row, _run(exit_code=0), _data("wbc", None, hold_at=4.009), spec)
    assert r["pass"] and r["detect_ms"] is None and r["fallback_ms"] == pytest.approx(10.1, abs=1e-3), r["failures"]
    r = fb.evaluate(row, _run(exit_code=0), _data("wbc", None, hold_at=4.011), spec)
    assert r["failures"] == ["plant fallback at 12.6 ms > 12.5 ms (fault (undetected) + 2 periods)"]
    r = fb.evaluate(row, _run(exit_code=0), _data("wbc", 0.3, hold_at=4.006), spec)
    assert "the stopped node was declared failed" in r["failures"]
    # the MPC stopped: the WBC's plan input may be 0.06 s old before it is stale
    r = fb.evaluate(ROW["stop-mpc"], _run(exit_code=0), _data("mpc", None, hold_at=None, fallback_at=4.062), spec)
    assert r["pass"], r["failures"]


def test_killing_the_wbc_of_a_door_run_puts_the_plant_into_its_hold_and_the_b1_stays_up(tmp_path):
    """A 4 s real-time door run, the WBC's process SIGKILLed at 2 s: the launcher notices, the
    set runs to the end on the plant's joint-driver hold, the base sinks less than 5 cm and
    nothing but the feet touches the floor."""
    from robot_stack.runtime.inspect_recording import read_recording

    rec = tmp_path / "kill-wbc.rrd"
    cmd = [sys.executable, "-m", "robot_stack", "launch", DOOR, "--mode", "realtime", "--duration", "4",
           "--record", str(rec), *NOMINAL]
    start = time.monotonic()
    run = fb.run_with_fault(cmd, ROW["kill-wbc"], 4.0, 2.0, 0.2, timeout_s=60.0)
    assert run["fault_monotonic"] is not None and rec.is_file(), run["output"]
    assert run["exit_code"] == 1, run["output"]          # the failure is reported, the set was not stopped
    data = read_recording(rec, keep=fb._keep)
    spec = json.loads(data.documents["/launch/config"])["spec"]
    r = fb.evaluate(ROW["kill-wbc"], run, data, spec)
    assert not r["set_stopped"] and r["detect_ms"] is not None and r["detect_ms"] < 1000.0
    hold = data.scalars["/nodes/plant/scalars/hold_active"]
    tf = run["fault_monotonic"] - run["ready"]["t0"]
    before = hold["value"][hold["wall_time"] < tf]
    # while the WBC ran, a hold only where its commands were late by 3 periods (a busy host, the start)
    assert before.size > 300 and np.mean(before) < 0.05
    late = hold["value"][hold["wall_time"] > tf + 0.1]
    assert late.size > 300 and np.all(late == 1.0)                     # in the hold to the end
    assert r["fallback_ms"] is not None and r["fallback_ms"] < 100.0
    assert r["fell"] is False and r["base_drop_cm"] < 5.0
    assert time.monotonic() - start < 60.0
