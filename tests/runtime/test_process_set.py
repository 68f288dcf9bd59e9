"""The demo set as four processes over Zenoh (loopback only, bounded in time): recording and inspect,
bad messages survived, a killed / frozen process noticed within 100 ms, clean stops, no orphans.

These tests check that a real-time run works: its processes, its recording, its clean stop and
its counts of bad messages. They assert no rate, deadline miss or latency: on a shared 2-core
host those are figures of the moment, measured by `robot-stack bench realtime` and `bench
jitter`. Where a count of ticks is checked it is a floor far below any rate (a quarter of
the nominal ticks), to show that rows were recorded and flushed, not that the node kept time."""

import os
import re
import signal
import time

import numpy as np
import pytest

from robot_stack.demo_process_set.messages import PLAN
from robot_stack.runtime.messages import encode
from .process_set import DEMO, LauncherProcess, inspect_json, node_processes, pid_alive

DETECTION_BOUND_S = 0.1
MIN_TICK_SHARE = 0.25   # floor on recorded ticks as a share of the nominal count (see the docstring)


def _noticed_at(line: str) -> float:
    return float(re.search(r"noticed at monotonic ([0-9.]+)", line).group(1))


def _inject(ready: dict, topic: str, payloads: list[bytes], interval_s: float) -> None:
    """Publish raw payloads on a data topic of the running set, from a separate Zenoh session."""
    import zenoh

    from robot_stack.runtime.zenoh_transport import Keys, session_config

    s = zenoh.open(session_config(["tcp/127.0.0.1:0"], [ready["launcher_endpoint"]]))
    try:
        pub = s.declare_publisher(Keys(ready["prefix"], ready["run_id"]).data(topic))
        time.sleep(0.2)
        for p in payloads:
            pub.put(p)
            time.sleep(interval_s)
    finally:
        s.close()


def test_realtime_run_records_four_processes_at_their_rates_and_survives_bad_messages(tmp_path):
    rrd = tmp_path / "run.rrd"
    launcher = LauncherProcess(str(DEMO), "--duration", "3", "--record", str(rrd))
    try:
        ready = launcher.ready()
        wrong_version = encode(PLAN.__class__(PLAN.name, 9, PLAN.fields), 0, 0.0, 0.0, {
            "t0": np.zeros(1), "dt": np.ones(1), "x_ref": np.zeros((2, 4)), "u_ref": np.zeros((1, 1)),
            "K": np.zeros((1, 4))})
        _inject(ready, "cartpole/plan", [b"not a message", wrong_version] * 4, 0.05)
        assert launcher.finish(timeout=60) == 0, "\n".join(launcher.lines)
    finally:
        launcher.kill()
    pids = ready["pids"]
    assert not any(pid_alive(p) for p in pids.values())
    rc, report = inspect_json(rrd)
    assert rc in (0, 1)  # 0 = budgets met; a busy shared machine may miss one, the run is still valid
    assert isinstance(report["budgets_met"], bool)
    nodes = {n["name"]: n for n in report["nodes"]}
    assert set(nodes) == {"plant", "estimator", "mpc", "controller"}
    assert len({n["pid"] for n in nodes.values()}) == 4
    assert {n: nodes[n]["pid"] for n in nodes} == pids
    for n in nodes.values():
        assert n["rate_hz"] > 0 and n["ticks"] >= MIN_TICK_SHARE * 3.0 * n["target_hz"], n
        assert 0 < n["compute_ms"]["p50"] <= n["compute_ms"]["p99"] <= n["compute_ms"]["max"]
        assert n["exit_code"] == 0
    # the thread's own CPU time per tick: recorded tick for tick, never more than the tick's wall time
    data0 = __import__("robot_stack.runtime.inspect_recording", fromlist=["read_recording"]).read_recording(rrd)
    for name in nodes:
        wall = data0.scalars[f"/nodes/{name}/timing/compute_ms"]["value"]
        cpu = data0.scalars[f"/nodes/{name}/timing/cpu_ms"]["value"]
        assert cpu.shape == wall.shape and np.all(cpu > 0)
        # (the thread CPU clock and the monotonic clock are read separately and the CPU clock is
        # accounted in slices: on a virtual machine they disagree by up to ~0.05 ms in most ticks
        # and by more in a rare one, so the bound is per tick for 99.9 % of them, and in sum
        # within 1 % + 0.1 ms: a node that is never preempted, such as the plant, has CPU = wall
        # in every tick, and then the clocks' rates show: the CPU clock runs on the scheduler's
        # raw clock, CLOCK_MONOTONIC is disciplined, and the plant's CPU sum can come out a
        # fraction of a percent above its wall sum. A process-wide or a ms-for-us clock would be
        # far outside this.)
        over = cpu > wall + 0.1
        assert np.count_nonzero(over) <= max(1, int(1e-3 * cpu.size)), (name, cpu[over], wall[over])
        assert cpu.sum() <= 1.01 * wall.sum() + 0.1, name
        assert nodes[name]["cpu_ms"]["p50"] <= nodes[name]["compute_ms"]["p50"] + 0.02
        # the loop's CPU since the previous tick's end holds the tick's own (one clock, nested
        # intervals), and the node cannot have used more than its core (the first tick has no
        # previous end: not measured, not recorded)
        loop = data0.scalars[f"/nodes/{name}/timing/loop_cpu_ms"]["value"]
        assert loop.size == cpu.size - 1 and np.all(loop >= cpu[1:])
        assert 0 < nodes[name]["loop_cpu_ms"]["core_share"] < 1.0
    plan_input = next(i for i in nodes["controller"]["inputs"] if i["topic"] == "cartpole/plan")
    assert 1 <= plan_input["rejected_by_reason"]["rejected_malformed"] <= 4
    assert 1 <= plan_input["rejected_by_reason"]["rejected_version"] <= 4
    assert plan_input["messages"] >= MIN_TICK_SHARE * 3.0 * 70  # real plans kept arriving beside the junk
    # Arrival of the plant's commands (record_arrival): after their source measurement, and never
    # later than the plant's first use of them (the age at use), message for message.
    force = next(i for i in nodes["plant"]["inputs"] if i["topic"] == "cartpole/force")
    arrival = force["arrival_latency_ms"]
    assert arrival["messages"] == force["messages"] > 0
    assert 0 < arrival["p50"] <= force["latency_ms"]["p50"] + 1e-6
    assert arrival["p99"] <= force["latency_ms"]["p99"] + 1e-6
    assert nodes["controller"]["errors"] == []
    # One recording holds every process, on both timelines, under the documented entity paths.
    from robot_stack.runtime.inspect_recording import read_recording

    data = read_recording(rrd)
    compute = data.scalars["/nodes/controller/timing/compute_ms"]
    steps = np.diff(np.sort(compute["sim_time"]))
    # every tick on the plant's 1 ms grid (the demo's tick_grid_s), at least 2 ms apart (a 400 Hz
    # period on that grid is 2 or 3 ms; a tick skipped on a busy host makes one step longer, still
    # on the grid)
    assert np.all(np.abs(steps * 1e3 - np.round(steps * 1e3)) < 1e-6)
    assert np.all(steps >= 0.002 - 1e-6)
    assert len(steps) >= MIN_TICK_SHARE * 3.0 * 400
    assert np.all(np.diff(compute["wall_time"]) >= 0) and compute["wall_time"][-1] > 2.5
    for path in ("/nodes/plant/inputs/cartpole/force/age_ms", "/nodes/estimator/inputs/cartpole/measurement/latency_ms",
                 "/nodes/mpc/timing/lateness_ms", "/nodes/plant/timing/deadline_miss", "/nodes/plant/scalars/theta"):
        assert data.scalars[path]["value"].size > 0, path
    assert "/launch/config" in data.documents and "/nodes/mpc/info" in data.documents
    rejected = data.scalars["/nodes/controller/inputs/cartpole/plan/rejected"]["value"]
    assert rejected[-1] == plan_input["rejected"] and np.all(np.diff(rejected) >= 0)  # cumulative, over time


@pytest.mark.parametrize("how", ["kill", "freeze"])
def test_a_dead_or_frozen_process_is_noticed_within_100_ms_and_the_set_stops_cleanly(tmp_path, how):
    rrd = tmp_path / "fault.rrd"
    launcher = LauncherProcess(str(DEMO), "--duration", "30", "--record", str(rrd))
    victim = None
    try:
        ready = launcher.ready()
        time.sleep(0.8)
        victim = ready["pids"]["estimator"]
        t_fault = time.monotonic()
        os.kill(victim, signal.SIGKILL if how == "kill" else signal.SIGSTOP)
        line = launcher.wait_for("failed:", timeout=10)
        assert "node estimator" in line
        assert ("liveliness" in line or "exited" in line) if how == "kill" else "no heartbeat" in line
        assert _noticed_at(line) - t_fault < DETECTION_BOUND_S, line
        assert launcher.finish(timeout=30) == 1
    finally:
        launcher.kill()
        if how == "freeze" and victim is not None and pid_alive(victim):
            os.kill(victim, signal.SIGKILL)   # never leave a stopped node behind a failed test
    assert not any(pid_alive(p) for p in ready["pids"].values())
    stopped = launcher.wait_for("stopped: exit codes", 1)
    for name in ("plant", "mpc", "controller"):
        assert f"{name}=0" in stopped  # the others stopped cleanly
    rc, report = inspect_json(rrd)
    assert rc == 1 and not report["budgets_met"]
    assert any("node estimator" in e and "failed" in e for e in report["events"])
    assert all(n["ticks"] >= MIN_TICK_SHARE * 0.6 * n["target_hz"] for n in report["nodes"])  # rows up to the fault (~0.6 s)


@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_sigterm_or_ctrl_c_stops_every_process_and_completes_the_recording(tmp_path, how):
    rrd = tmp_path / "term.rrd"
    launcher = LauncherProcess(str(DEMO), "--duration", "30", "--record", str(rrd))
    try:
        ready = launcher.ready()
        time.sleep(1.0)
        if how == "sigterm":
            launcher.proc.send_signal(signal.SIGTERM)  # to the launcher only
        else:
            os.killpg(launcher.proc.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches the whole group
        assert launcher.finish(timeout=30) == (143 if how == "sigterm" else 130)
    finally:
        launcher.kill()
    assert not any(pid_alive(p) for p in ready["pids"].values())
    assert not set(ready["pids"].values()) & set(node_processes())
    stopped = launcher.wait_for("stopped: exit codes", 1)
    assert all(f"{n}=0" in stopped for n in ready["pids"])
    rc, report = inspect_json(rrd)
    for n in report["nodes"]:
        assert n["exit_code"] == 0
        assert n["ticks"] >= MIN_TICK_SHARE * 1.0 * n["target_hz"]  # about a second of rows, flushed at the stop


def test_with_on_failure_continue_dependents_take_their_fallback(tmp_path):
    """Kill the planner: the controller's plan goes stale and it balances on its own gain."""
    rrd = tmp_path / "continue.rrd"
    launcher = LauncherProcess(str(DEMO), "--duration", "2.5", "--record", str(rrd),
                               "--set", "health.on_failure=\"continue\"")
    try:
        ready = launcher.ready()
        time.sleep(1.0)
        os.kill(ready["pids"]["mpc"], signal.SIGKILL)
        launcher.wait_for("continue on their fallbacks", timeout=10)
        assert launcher.finish(timeout=30) == 1
    finally:
        launcher.kill()
    from robot_stack.runtime.inspect_recording import read_recording

    data = read_recording(rrd)
    fallback = data.scalars["/nodes/controller/scalars/plan_fallback"]
    theta = data.scalars["/nodes/plant/scalars/theta"]
    t_end = fallback["wall_time"][-1]
    assert np.all(fallback["value"][fallback["wall_time"] > t_end - 0.5] == 1.0)
    early = fallback["value"][(fallback["wall_time"] > 0.2) & (fallback["wall_time"] < 0.6)]
    # while the planner lived the controller used its plans (how many were fresh is a figure of the
    # host's minute, not of the code)
    assert early.size > 0 and np.count_nonzero(early == 0.0) >= MIN_TICK_SHARE * early.size
    late = theta["value"][theta["wall_time"] > t_end - 0.5]
    assert late.size > 0 and np.max(np.abs(late)) < 0.1  # still balanced without plans


def test_distributed_lockstep_equals_in_process_lockstep_bit_for_bit(tmp_path):
    """Four processes on simulated time give exactly the in-process trajectory: distribution changes nothing."""
    from robot_stack.runtime.inspect_recording import read_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.lockstep import run_lockstep

    duration = 0.25
    rrd = tmp_path / "dl.rrd"
    launcher = LauncherProcess(str(DEMO), "--mode", "distributed-lockstep", "--duration", str(duration),
                               "--record", str(rrd))
    try:
        ready = launcher.ready()
        assert launcher.finish(timeout=120) == 0, "\n".join(launcher.lines)
    finally:
        launcher.kill()
    assert len(set(ready["pids"].values())) == 4
    reference = run_lockstep(load_launch_config(DEMO), duration)
    data = read_recording(rrd)
    for node, name in [("plant", "x"), ("plant", "theta"), ("plant", "force"), ("estimator", "theta_hat"),
                       ("controller", "force"), ("mpc", "target")]:
        series = data.scalars[f"/nodes/{node}/scalars/{name}"]
        order = np.argsort(series["sim_time"], kind="stable")
        ref = reference.columns[node][f"scalar/{name}"]
        np.testing.assert_array_equal(series["sim_time"][order], reference.columns[node]["t_s"])
        assert series["value"][order].tobytes() == ref.tobytes(), (node, name)


@pytest.mark.slow
def test_run_demo_launches_records_and_reports(tmp_path, capsys):
    from robot_stack.runtime.demo import run_demo

    rrd = tmp_path / "demo.rrd"
    code = run_demo(3.0, str(rrd))
    out = capsys.readouterr().out
    assert code in (0, 1)  # 1 only if a budget was missed on a busy machine
    assert "budgets met:" in out and rrd.is_file()
    for name in ("plant", "estimator", "mpc", "controller"):
        assert name in out


FAULT_SET = """
[launch]
name = "fault"
duration_s = 20.0
[health]
heartbeat_period_s = 0.01
heartbeat_timeout_s = 0.06
startup_timeout_s = 30.0
stop_timeout_s = 2.0
[timing]
spin_s = 0.00005
realtime_policy = "fifo"
realtime_priority = 50
telemetry_period_s = 0.1
[budgets]
max_deadline_miss_fraction = 0.005
[nodes.source]
class = "robot_stack.runtime.fault_nodes:TickSource"
rate_hz = 200.0
outputs.count = "count"
[nodes.sink]
class = "robot_stack.runtime.fault_nodes:RaiseAfter"
rate_hz = 200.0
offset_s = 0.001
inputs.count = { topic = "count", max_age_s = 0.05 }
params = { ticks = 100 }
"""


def test_a_node_that_raises_is_logged_with_its_traceback_and_the_set_stops(tmp_path):
    cfg = tmp_path / "fault.toml"
    cfg.write_text(FAULT_SET)
    rrd = tmp_path / "fault.rrd"
    launcher = LauncherProcess(str(cfg), "--record", str(rrd))
    try:
        ready = launcher.ready()
        assert launcher.finish(timeout=30) == 1
    finally:
        launcher.kill()
    assert not any(pid_alive(p) for p in ready["pids"].values())
    stopped = launcher.wait_for("stopped: exit codes", 1)
    assert "sink=3" in stopped and "source=0" in stopped
    rc, report = inspect_json(rrd)
    assert rc == 1 and not report["budgets_met"]
    sink = next(n for n in report["nodes"] if n["name"] == "sink")
    assert sink["ticks"] == 100
    assert any("Traceback" in e and "deliberate failure at tick 101" in e for e in sink["errors"])


def test_node_processes_die_with_a_killed_launcher():
    """Even SIGKILL on the launcher leaves no orphans: each node has PR_SET_PDEATHSIG."""
    launcher = LauncherProcess(str(DEMO), "--duration", "30")
    ready = {"pids": {}}
    try:
        ready = launcher.ready()
        time.sleep(0.3)
        launcher.proc.kill()
        launcher.proc.wait()
        give_up = time.monotonic() + 10
        while any(pid_alive(p) for p in ready["pids"].values()) and time.monotonic() < give_up:
            time.sleep(0.05)
        assert not any(pid_alive(p) for p in ready["pids"].values())
    finally:
        launcher.kill()
        for p in ready["pids"].values():
            if pid_alive(p):
                os.kill(p, signal.SIGKILL)


def test_a_hung_node_is_killed_with_its_python_stack_in_the_recording(tmp_path):
    """A control loop spinning in its step: no heartbeat, SIGUSR1 -> its stacks, SIGKILL."""
    cfg = tmp_path / "hang.toml"
    cfg.write_text(FAULT_SET.replace("fault_nodes:RaiseAfter", "fault_nodes:HangAfter"))
    rrd = tmp_path / "hang.rrd"
    launcher = LauncherProcess(str(cfg), "--record", str(rrd))
    try:
        ready = launcher.ready()
        line = launcher.wait_for("failed:", timeout=20)
        assert "node sink" in line and "no heartbeat" in line
        assert launcher.finish(timeout=30) == 1
    finally:
        launcher.kill()
    assert not any(pid_alive(p) for p in ready["pids"].values())
    rc, report = inspect_json(rrd)
    sink = next(n for n in report["nodes"] if n["name"] == "sink")
    dump = next(e for e in sink["errors"] if "declared hung" in e)
    # the main thread's stack, innermost first: the busy loop inside the node's step
    assert "spin_forever" in dump and "fault_nodes.py" in dump and "step" in dump
