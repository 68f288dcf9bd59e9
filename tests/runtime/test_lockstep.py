"""In-process lockstep: bit-identical across runs, the closed loop balances and tracks, stale inputs
trigger fallbacks, malformed messages are counted, a raising node ends the run with its traceback."""

import numpy as np
import pytest

from robot_stack.config import Config, repo_configs_dir
from robot_stack.runtime.launch_config import load_launch_config, parse_launch_config
from robot_stack.runtime.lockstep import run_lockstep, schedule
from robot_stack.runtime.messages import encode
from robot_stack.runtime.node import build_node, load_node_class
from robot_stack.runtime.node_runner import NodeRunner

DEMO = repo_configs_dir() / "launch" / "demo.toml"


def test_schedule_orders_ticks_by_time_then_config_order():
    spec = load_launch_config(DEMO)
    ticks = list(schedule(spec, 0.03))
    times = [t for t, _ in ticks]
    assert times == sorted(times)
    counts = np.bincount([i for _, i in ticks], minlength=4)
    assert list(counts) == [30, 30, 3, 12]  # 1 kHz, 1 kHz, 70 Hz (0, 14.29, 28.57 ms), 400 Hz
    assert ticks[0] == (0, 0) and ticks[1] == (0, 2)  # plant before mpc at t = 0 (file order)


def test_lockstep_is_bit_identical_across_runs_and_balances_the_pole():
    spec = load_launch_config(DEMO)
    a = run_lockstep(spec, 3.0)
    b = run_lockstep(spec, 3.0)
    assert a.exit_code == b.exit_code == 0
    for node in ("plant", "estimator", "controller", "mpc"):
        for col in a.columns[node]:
            if col.startswith("scalar/") or col == "t_s":
                assert a.columns[node][col].tobytes() == b.columns[node][col].tobytes(), (node, col)
    plant = a.columns["plant"]
    t, x, theta = plant["t_s"], plant["scalar/x"], plant["scalar/theta"]
    assert len(t) == 3000
    assert np.max(np.abs(theta)) < 0.1  # balanced from a 0.05 rad start while the cart moves
    # The set point is +0.2 m for the first 2 s: the cart gets there.
    assert abs(np.mean(x[(t > 1.5) & (t < 2.0)]) - 0.2) < 0.03
    # The estimator follows the true state to within a few sensor-noise widths.
    est = a.columns["estimator"]
    assert np.max(np.abs(est["scalar/theta_hat"][100:] - theta[100:])) < 0.01
    # A different seed changes the sensor noise, hence the trajectory.
    c = run_lockstep(load_launch_config(DEMO, ["launch.seed=7"]), 0.5)
    assert not np.array_equal(c.columns["plant"]["scalar/x"], plant["scalar/x"][:500])


def _runner(spec, name):
    ns = spec.node(name)
    node = build_node(load_node_class(ns.class_path), Config.from_dict(ns.params), ns.seed, ns.rate_hz)
    return NodeRunner(ns, node, 64)


def test_stale_plan_triggers_the_tracker_fallback_and_bad_payloads_are_counted():
    from robot_stack.demo_process_set.messages import PLAN, STATE_ESTIMATE

    spec = load_launch_config(DEMO)
    r = _runner(spec, "controller")
    x_hat = np.array([0.1, 0.02, 0.0, 0.0])
    plan = {"t0": np.array([0.0]), "dt": np.array([0.02]), "x_ref": np.zeros((51, 4)),
            "u_ref": np.zeros((50, 1)), "K": np.array([[1.0, 2.0, 3.0, 4.0]])}
    assert r.offer("estimate", encode(STATE_ESTIMATE, 0, 0.0, 0.0, {"x_hat": x_hat}))
    assert r.offer("plan", encode(PLAN, 0, 0.0, 0.0, plan))
    r.tick(0.001, 0.001, 0.0)
    assert r.node.fallback == 0.0 and r.node.u_des == pytest.approx(-(1.0 * 0.1 + 2.0 * 0.02))
    # Garbage and a future version: rejected, counted, the last good plan is kept.
    assert not r.offer("plan", b"\x00" * 10)
    future = encode(PLAN.__class__(PLAN.name, 2, PLAN.fields), 1, 0.0, 0.0, plan)
    assert not r.offer("plan", future)
    assert r.counters["in/cartpole/plan/rejected_malformed"] == 1
    assert r.counters["in/cartpole/plan/rejected_version"] == 1
    # 0.1 s later the plan (max age 0.06 s) is stale; the estimate is refreshed.
    assert r.offer("estimate", encode(STATE_ESTIMATE, 1, 0.1, 0.0, {"x_hat": x_hat}))
    r.tick(0.1, 0.1, 0.0)
    assert r.node.fallback == 1.0
    assert r.counters["in/cartpole/plan/stale_ticks"] == 1
    assert any("stale" in text for _, text in r.drain_events())
    k = r.node.k_fallback[0]
    assert r.node.u_des == pytest.approx(-(k[1] * 0.02))  # holds the cart where it is, balances the pole


def test_a_raising_node_ends_the_run_with_its_traceback_in_the_recording(tmp_path):
    from robot_stack.runtime.inspect_recording import inspect_recording

    cfg = Config.from_dict({
        "launch": {"name": "fault", "duration_s": 1.0},
        "health": {"heartbeat_period_s": 0.01, "heartbeat_timeout_s": 0.08, "startup_timeout_s": 10.0,
                   "stop_timeout_s": 2.0},
        "timing": {"spin_s": 0.0, "realtime_policy": "other", "realtime_priority": 50, "telemetry_period_s": 0.1},
        "budgets": {"max_deadline_miss_fraction": 0.01},
        "nodes": {
            "source": {"class": "robot_stack.runtime.fault_nodes:TickSource", "rate_hz": 100.0,
                       "outputs": {"count": "count"}},
            "sink": {"class": "robot_stack.runtime.fault_nodes:RaiseAfter", "rate_hz": 100.0,
                     "inputs": {"count": {"topic": "count", "max_age_s": 0.05}}, "params": {"ticks": 5}},
        }}, source="fault.toml")
    spec = parse_launch_config(cfg)
    path = tmp_path / "fault.rrd"
    res = run_lockstep(spec, 1.0, str(path))
    assert res.exit_code == 1
    assert res.counters["sink"]["ticks"] == 5 and res.counters["sink"]["errors"] == 1
    report = inspect_recording(path)
    sink = next(n for n in report["nodes"] if n["name"] == "sink")
    assert not report["budgets_met"] and not sink["budgets_met"]
    assert report["machine"]["cores"] >= 1 and report["machine"]["reference_work_us"] > 0  # stored at the start
    assert any("deliberate failure at tick 6" in e and "Traceback" in e for e in sink["errors"])


def test_an_output_of_the_wrong_shape_is_a_node_error_naming_the_field():
    from robot_stack.runtime.fault_nodes import TickSource
    from robot_stack.runtime.launch_config import NodeSpec

    class BadShape(TickSource):
        def step(self, t, inputs):
            return {"count": {"n": np.zeros(3)}}

    ns = NodeSpec(name="bad", class_path="x:BadShape", rate_hz=10.0, offset_s=0.0, cpus=(), inputs={},
                  outputs={"count": "count"}, stamp_from=None, params={}, seed=0, min_rate_hz=0.0,
                  compute_p99_ms=None, latency_p99_ms={})
    r = NodeRunner(ns, BadShape(Config.from_dict({}), np.random.default_rng(0), 10.0), 8)
    with pytest.raises(ValueError, match="field 'n' has shape"):
        r.tick(0.0, 0.0, 0.0)
    (level, text), = r.drain_events()
    assert level == "ERROR" and "Traceback" in text and r.counters["errors"] == 1


def test_inspect_json_schema_and_verdict_from_the_budgets_stored_in_the_recording(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    ok, missed = tmp_path / "ok.rrd", tmp_path / "missed.rrd"
    # Compute times are wall-clock: lift those budgets so the verdict depends on rates alone.
    lax = ["nodes.mpc.budget.compute_p99_ms=1e6", "nodes.controller.budget.compute_p99_ms=1e6"]
    run_lockstep(load_launch_config(DEMO, lax), 0.5, str(ok))
    # A budget no run can meet: the verdict must fail from what the file holds alone.
    run_lockstep(load_launch_config(DEMO, lax + ["nodes.mpc.budget.min_rate_hz=71.0"]), 0.5, str(missed))

    def inspect(path):
        proc = subprocess.run([sys.executable, "-m", "robot_stack.runtime.inspect_command", str(path), "--json"],
                              cwd=root, capture_output=True, text=True, timeout=60)
        return proc.returncode, json.loads(proc.stdout)

    rc, report = inspect(ok)
    assert rc == 0 and report["budgets_met"] is True and report["mode"] == "lockstep"
    for n in report["nodes"]:
        assert {"name", "pid", "target_hz", "rate_hz", "compute_ms", "deadline_misses", "ticks"} <= set(n)
        assert set(n["compute_ms"]) == {"p50", "p99", "max"}
        assert n["rate_hz"] == pytest.approx(n["target_hz"], rel=0.01)  # simulated time in lockstep
    # 70 Hz runs on a 14 285 714 ns grid: its 36th tick falls at 499.99999 ms, inside the 0.5 s.
    assert [n["ticks"] for n in report["nodes"]] == [500, 500, 36, 200]
    rc, report = inspect(missed)
    assert rc == 1 and report["budgets_met"] is False
    mpc = next(n for n in report["nodes"] if n["name"] == "mpc")
    assert not mpc["budgets_met"]
    assert [c["check"] for c in mpc["checks"] if not c["ok"]] == ["rate_hz >= min_rate_hz"]
    assert all(n["budgets_met"] for n in report["nodes"] if n["name"] != "mpc")


def test_inspect_flags_a_recording_that_lost_a_telemetry_batch(tmp_path, monkeypatch):
    from robot_stack.runtime import lockstep
    from robot_stack.runtime.inspect_recording import inspect_recording
    from robot_stack.runtime.recording import Recorder

    spec = load_launch_config(repo_configs_dir() / "launch" / "demo.toml")
    monkeypatch.setattr(lockstep, "TELEMETRY_CAPACITY", 64)   # several batches per node in 0.5 s
    whole = tmp_path / "whole.rrd"
    run_lockstep(spec, 0.5, str(whole))
    check = "telemetry rows == ticks the node counted"

    def verdicts(path):
        return {n["name"]: next(c for c in n["checks"] if c["check"] == check) for n in inspect_recording(path)["nodes"]}

    assert all(c["ok"] and c["value"] == c["limit"] > 0 for c in verdicts(whole).values())
    add, seen = Recorder.add, []

    def lose_the_plants_second_batch(self, batch):
        if batch.node == "plant":
            seen.append(batch)
            if len(seen) == 2:
                return
        add(self, batch)

    monkeypatch.setattr(Recorder, "add", lose_the_plants_second_batch)
    lossy = tmp_path / "lossy.rrd"
    run_lockstep(spec, 0.5, str(lossy))
    v = verdicts(lossy)
    assert not v["plant"]["ok"] and v["plant"]["limit"] - v["plant"]["value"] == 64
    assert v["controller"]["ok"]


def test_a_toggling_stale_input_is_reported_at_most_once_a_second_and_counted_in_full():
    """An input that goes stale and fresh again every few ticks (a busy host) gives one WARN per
    second of node time, naming the episodes in between; every stale tick is counted."""
    from robot_stack.demo_process_set.messages import STATE_ESTIMATE

    spec = load_launch_config(DEMO)
    r = _runner(spec, "controller")
    x_hat = np.array([0.1, 0.02, 0.0, 0.0])
    t, seq, stale_ticks, warns, infos = 0.0, 0, 0, [], []
    max_age = spec.node("controller").inputs["estimate"].max_age_s
    for k in range(2500):          # 2.5 s at 1 kHz; the estimate refreshed except in every 10th tick
        t = 0.001 * k
        if k % 10 != 0:
            r.offer("estimate", encode(STATE_ESTIMATE, seq, t, 0.0, {"x_hat": x_hat}))
            seq += 1
            r.tick(t, t, 0.0)
        else:
            r.tick(t, t + max_age + 0.001, 0.0)   # aged past max_age_s: stale this tick
            stale_ticks += 1
        for level, text in r.drain_events():
            if "estimate" in text and "stale" in text:
                warns.append((t, text))
            elif "estimate" in text and "fresh again" in text:
                infos.append(t)
    assert r.counters["in/cartpole/estimate/stale_ticks"] == stale_ticks   # tick 0 too (nothing received yet)
    assert [round(w[0], 3) for w in warns] == [0.01, 1.01, 2.01]
    assert "99 more stale episodes" in warns[1][1] and "more stale" not in warns[0][1]
    assert len(infos) == 3                                      # only after a reported episode
