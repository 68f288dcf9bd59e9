"""Fault injection ([faults.TOPIC] of a launch config): validation, the FaultyPublisher's draws
and junk, the receivers' refusals, and one bounded real-time run of the runtime's fault nodes
in which the injected and the counted numbers must agree."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.fault_injection import FaultyPublisher, junk, wrap_publishers
from robot_stack.runtime.fault_nodes import COUNT
from robot_stack.runtime.launch_config import FaultSpec, LaunchSpec, parse_launch_config
from robot_stack.runtime.messages import encode

from .launch_tables import BASE
from .process_set import ROOT, LauncherProcess, pid_alive

SOURCE = {"class": "robot_stack.runtime.fault_nodes:TickSource", "rate_hz": 200.0, "outputs": {"count": "count"}}
SINK = {"class": "robot_stack.runtime.fault_nodes:CountSink", "rate_hz": 200.0, "offset_s": 0.001,
        "inputs": {"count": {"topic": "count", "max_age_s": 0.05}}}


def _spec(faults: dict) -> LaunchSpec:
    data = {**BASE, "nodes": {"source": dict(SOURCE), "sink": dict(SINK)}, "faults": faults}
    return parse_launch_config(Config.from_dict(data, source="faults.toml"))


def test_a_faults_table_is_parsed_with_its_defaults_and_survives_the_dict_round_trip():
    spec = _spec({"count": {"loss": 0.1, "corrupt": "nan", "start_s": 1.0, "stop_s": 2.0, "seed": 3}})
    f = spec.faults["count"]
    assert (f.loss, f.corrupt, f.corrupt_rate_hz, f.start_s, f.stop_s, f.seed) == (0.1, "nan", 1000.0, 1.0, 2.0, 3)
    assert f.active and LaunchSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert _spec({"count": {}}).faults["count"].stop_s == math.inf
    assert not _spec({"count": {"loss": 0.0}}).faults["count"].active
    old = spec.to_dict()
    del old["faults"]                      # a spec stored before the table existed
    assert LaunchSpec.from_dict(old).faults == {}


@pytest.mark.parametrize("table, key", [
    ({"loss": 1.5}, "faults.count.loss"),
    ({"loss": -0.1}, "faults.count.loss"),
    ({"duplicate": "often"}, "faults.count.duplicate"),
    ({"reorder": 2}, "faults.count.reorder"),
    ({"delay_fraction": 0.1}, "faults.count.delay_ms"),
    ({"delay_ms": -1.0}, "faults.count.delay_ms"),
    ({"corrupt": "zero"}, "faults.count.corrupt"),
    ({"corrupt_rate_hz": 0.0}, "faults.count.corrupt_rate_hz"),
    ({"start_s": 2.0, "stop_s": 1.0}, "faults.count.stop_s"),
    ({"start_s": -1.0}, "faults.count.start_s"),
    ({"seed": 1.5}, "faults.count.seed"),
    ({"los": 0.1}, "los"),
])
def test_bad_fault_tables_are_config_errors_naming_the_file_and_key(table, key):
    with pytest.raises(ConfigError) as err:
        _spec({"count": table})
    assert "faults.toml" in str(err.value) and key in str(err.value)


def test_a_fault_on_a_topic_nobody_publishes_is_refused():
    with pytest.raises(ConfigError, match=r"faults.toml.*faults.nothing.*no node publishes"):
        _spec({"nothing": {"loss": 0.1}})


def test_lockstep_modes_refuse_injected_faults():
    from robot_stack.runtime.launcher import launch

    spec = _spec({"count": {"loss": 0.1}})
    for mode in ("lockstep", "distributed-lockstep"):
        with pytest.raises(ConfigError, match="real time only"):
            launch(spec, mode, 0.1)


class _Pub:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload) -> None:
        self.sent.append(bytes(payload))


def _messages(n: int) -> list[bytes]:
    return [bytes(encode(COUNT, i, 0.01 * i, 0.01 * i, {"n": np.array([float(i)])})) for i in range(n)]


def _inject(fault: FaultSpec, n: int = 4000, seed: int = 0) -> tuple[_Pub, dict]:
    pub, counters = _Pub(), {}
    faulty = FaultyPublisher(pub, fault, COUNT, seed, counters)
    faulty._t_start, faulty._t_stop = -math.inf, math.inf   # always inside the window
    for m in _messages(n):
        faulty.put(m)
    return pub, counters


def test_no_wrapper_unless_a_fault_is_configured_for_the_topic():
    spec = _spec({"count": {"loss": 0.0}})
    raw = _Pub()
    assert wrap_publishers(spec, spec.node("source"), {"count": COUNT}, {"count": raw}, {})["count"] is raw
    spec = _spec({"count": {"loss": 0.1}})
    assert isinstance(wrap_publishers(spec, spec.node("source"), {"count": COUNT}, {"count": raw}, {})["count"],
                      FaultyPublisher)


def test_loss_duplicate_and_reorder_follow_their_probabilities_and_the_seed():
    n = 4000
    pub, c = _inject(FaultSpec("count", loss=0.1, duplicate=0.05, reorder=0.05))
    assert c["fault/count/sent"] == n
    for what, p in (("dropped", 0.1), ("duplicated", 0.05 * 0.9), ("reordered", 0.05 * 0.9)):
        k = c[f"fault/count/{what}"]
        assert abs(k - p * n) < 4 * math.sqrt(n * p * (1 - p)), (what, k)   # within 4 sigma of the binomial mean
    # every message handed over is sent once, twice or not at all, as counted
    assert len(pub.sent) == n - c["fault/count/dropped"] + c["fault/count/duplicated"]
    seqs = [int.from_bytes(m[16:24], "little") for m in pub.sent]
    assert sum(1 for a, b in zip(seqs, seqs[1:]) if b < a) == c["fault/count/reordered"]
    again, c2 = _inject(FaultSpec("count", loss=0.1, duplicate=0.05, reorder=0.05))
    assert again.sent == pub.sent and c2 == c                              # seeded: the same faults
    other, _ = _inject(FaultSpec("count", loss=0.1, duplicate=0.05, reorder=0.05, seed=1))
    assert other.sent != pub.sent


def test_junk_is_refused_by_a_receiver_which_keeps_its_newest_good_message():
    from robot_stack.runtime.launch_config import NodeSpec, InputSpec
    from robot_stack.runtime.fault_nodes import CountSink
    from robot_stack.runtime.node_runner import NodeRunner

    ns = NodeSpec(name="sink", class_path="x", rate_hz=100.0, offset_s=0.0, cpus=(), seed=0,
                  inputs={"count": InputSpec("count", "count", 1.0)}, outputs={}, stamp_from=None, params={},
                  min_rate_hz=0.0, compute_p99_ms=None, latency_p99_ms={})
    runner = NodeRunner(ns, CountSink(Config.from_dict({}), None, 100.0), 8)
    good = _messages(3)
    assert runner.offer("count", good[1])
    for kind in ("nan", "inf", "malformed", "wrong_version"):
        assert not runner.offer("count", junk(kind, COUNT, good[1]))
    assert not runner.offer("count", good[1])      # a copy
    assert not runner.offer("count", good[0])      # an older one
    assert runner.latest_seq("count") == 1
    assert runner.offer("count", good[2]) and runner.latest_seq("count") == 2
    c = runner.counters
    assert (c["in/count/rejected_nonfinite"], c["in/count/rejected_malformed"], c["in/count/rejected_version"],
            c["in/count/rejected_old"], c["in/count/accepted"]) == (2, 1, 1, 2, 2)


FAULT_SET = """
[launch]
name = "faults"
duration_s = 3.0
seed = 5
[health]
heartbeat_period_s = 0.02
heartbeat_timeout_s = 0.5
startup_timeout_s = 30.0
stop_timeout_s = 2.0
on_failure = "stop"
[timing]
spin_s = 0.0
realtime_policy = "fifo"
realtime_priority = 50
telemetry_period_s = 0.1
[budgets]
max_deadline_miss_fraction = 1.0
[nodes.source]
class = "robot_stack.runtime.fault_nodes:TickSource"
rate_hz = 200.0
outputs.count = "count"
[nodes.sink]
class = "robot_stack.runtime.fault_nodes:CountSink"
rate_hz = 200.0
offset_s = 0.001
inputs.count = {{ topic = "count", max_age_s = 0.05 }}
[faults.count]
loss = 0.2
duplicate = 0.1
corrupt = "{corrupt}"
corrupt_rate_hz = 500.0
start_s = 0.5
stop_s = 2.5
"""


@pytest.mark.parametrize("corrupt", ["nan", "malformed"])
def test_a_seeded_real_time_run_counts_every_injected_fault_at_the_receiver(tmp_path, corrupt):
    """Source and sink at 200 Hz for 3 s; from 0.5 to 2.5 s the source's publisher drops 20 % of
    its messages, sends 10 % twice, and floods the topic with junk at 500 Hz. The sink refuses
    every junk message and every copy, and takes every other message that was sent."""
    from robot_stack.runtime.inspect_recording import read_recording

    cfg = tmp_path / "faults.toml"
    cfg.write_text(FAULT_SET.format(corrupt=corrupt))
    rec = tmp_path / "faults.rrd"
    launcher = LauncherProcess(str(cfg), "--record", str(rec))
    try:
        ready = launcher.ready()
        code = launcher.finish(timeout=30)
    finally:
        launcher.kill()
    assert not any(pid_alive(p) for p in ready["pids"].values())
    assert code == 0, "\n".join(launcher.lines)
    data = read_recording(rec, keep=lambda e: e.endswith("/summary"))
    src = json.loads(data.documents["/nodes/source/summary"])
    sink = json.loads(data.documents["/nodes/sink/summary"])
    sent, dropped, dup = (src[f"fault/count/{k}"] for k in ("sent", "dropped", "duplicated"))
    corrupted = src["fault/count/corrupted"]
    assert 300 < sent <= 402                                        # 2 s at 200 Hz
    assert abs(dropped - 0.2 * sent) < 4 * math.sqrt(sent * 0.2 * 0.8)
    assert abs(dup - 0.08 * sent) < 4 * math.sqrt(sent * 0.08 * 0.92)
    assert 800 < corrupted <= 1001                                  # 2 s at 500 Hz
    what = "rejected_nonfinite" if corrupt == "nan" else "rejected_malformed"
    assert sink[f"in/count/{what}"] == corrupted
    assert sink["in/count/rejected_old"] == dup
    assert sink.get("in/count/dropped_unread", 0) == 0
    # every message that was sent (once) is taken: published minus dropped (the last one may
    # come after the sink's last tick)
    assert src["out/count/published"] - dropped - 1 <= sink["in/count/accepted"] <= src["out/count/published"] - dropped


def test_a_door_run_counts_every_junk_message_and_keeps_the_valid_ones(tmp_path):
    """The real-time door set for 4 s with malformed torque commands and NaN sensor readings at
    1 kHz from 1.5 to 3.5 s: the plant refuses every malformed command and the estimator every
    NaN reading (none pushed out unread), and both take at least 99 % of the valid messages."""
    from robot_stack.runtime.inspect_recording import read_recording

    door = open(os.path.join(ROOT, "configs", "launch", "b1_z1_door.toml"), encoding="utf-8").read()
    cfg = tmp_path / "door_faults.toml"
    cfg.write_text(door + '\n[faults."b1_z1/tau"]\ncorrupt = "malformed"\nstart_s = 1.5\nstop_s = 3.5\n'
                   '[faults."b1_z1/sensors"]\ncorrupt = "nan"\nstart_s = 1.5\nstop_s = 3.5\n', encoding="utf-8")
    rec = tmp_path / "door_faults.rrd"
    launcher = LauncherProcess(str(cfg), "--mode", "realtime", "--duration", "4", "--record", str(rec),
                               "--set", 'nodes.mpc.params.controller="nominal"',    # no trained model needed
                               "--set", 'nodes.wbc.params.controller="nominal"')
    try:
        ready = launcher.ready(timeout=120)
        launcher.finish(timeout=60)
    finally:
        launcher.kill()
    assert not any(pid_alive(p) for p in ready["pids"].values())
    data = read_recording(rec, keep=lambda e: e.endswith("/summary"))
    s = {n: json.loads(data.documents[f"/nodes/{n}/summary"]) for n in ("plant", "estimator", "wbc")}
    tau_junk, sensor_junk = s["wbc"]["fault/b1_z1/tau/corrupted"], s["plant"]["fault/b1_z1/sensors/corrupted"]
    assert tau_junk > 1500 and sensor_junk > 1500                     # ~2000 each: 2 s at 1 kHz
    assert s["plant"]["in/b1_z1/tau/rejected_malformed"] + s["plant"].get("in/b1_z1/tau/dropped_unread", 0) == tau_junk
    assert s["estimator"]["in/b1_z1/sensors/rejected_nonfinite"] \
        + s["estimator"].get("in/b1_z1/sensors/dropped_unread", 0) == sensor_junk
    assert s["plant"]["in/b1_z1/tau/accepted"] >= 0.99 * s["wbc"]["out/b1_z1/tau/published"]
    assert s["estimator"]["in/b1_z1/sensors/accepted"] >= 0.99 * s["plant"]["out/b1_z1/sensors/published"]


def test_a_message_held_at_the_windows_end_is_still_overtaken_and_counted_when_sent():
    pub, counters = _Pub(), {}
    faulty = FaultyPublisher(pub, FaultSpec("count", reorder=1.0), COUNT, 0, counters)
    faulty._t_start, faulty._t_stop = -math.inf, math.inf
    first, second, third = _messages(3)
    faulty.put(first)                                    # held
    assert pub.sent == [] and counters["fault/count/reordered"] == 0
    faulty._t_stop = -math.inf                           # the window ends
    faulty.put(second)
    faulty.put(third)
    assert pub.sent == [second, first, third] and counters["fault/count/reordered"] == 1
    faulty._t_stop = math.inf
    faulty.put(first)                                    # held again, never released: not counted
    assert counters["fault/count/reordered"] == 1


def test_a_delayed_message_is_counted_when_the_timer_sends_it():
    import time

    pub, counters = _Pub(), {}
    faulty = FaultyPublisher(pub, FaultSpec("count", delay_fraction=1.0, delay_ms=1.0), COUNT, 0, counters)
    faulty._t_start, faulty._t_stop = -math.inf, math.inf
    try:
        faulty.put(_messages(1)[0])
        give_up = time.monotonic() + 5.0
        while not pub.sent and time.monotonic() < give_up:
            time.sleep(0.001)
        for _ in range(100):                             # the count follows the put
            if counters["fault/count/delayed"]:
                break
            time.sleep(0.001)
        assert len(pub.sent) == 1 and counters["fault/count/delayed"] == 1
    finally:
        faulty.close()


def test_junk_goes_through_its_own_publisher_and_each_one_counted_was_put():
    import time

    pub, junk_pub, counters = _Pub(), _Pub(), {}
    faulty = FaultyPublisher(pub, FaultSpec("count", corrupt="malformed", corrupt_rate_hz=1000.0), COUNT, 0,
                             counters, junk_pub)
    faulty.put(_messages(1)[0])                          # before the window: sent as is
    now = time.monotonic()
    faulty.fault = FaultSpec("count", corrupt="malformed", corrupt_rate_hz=1000.0, start_s=0.0, stop_s=0.05)
    faulty.start(now)
    try:
        give_up = now + 5.0
        while faulty._flood.is_alive() and time.monotonic() < give_up:
            time.sleep(0.005)
        assert not faulty._flood.is_alive()
    finally:
        faulty.close()
    assert len(pub.sent) == 1 and 0 < len(junk_pub.sent) == counters["fault/count/corrupted"]


def test_the_junk_of_a_zenoh_data_publisher_waits_for_the_link_in_a_queue_of_its_own():
    import zenoh

    from robot_stack.runtime.zenoh_transport import blocking_twin, data_publisher, session_config

    assert blocking_twin(_Pub()) is None
    with zenoh.open(session_config([], [])) as session:
        for plane in ("plain", "express"):
            pub = data_publisher(session, f"faults/test/{plane}", plane)
            twin = blocking_twin(pub)
            assert str(twin.key_expr) == str(pub.key_expr)
            assert twin.congestion_control == zenoh.CongestionControl.BLOCK
            assert pub.congestion_control == zenoh.CongestionControl.DROP
            assert twin.priority == zenoh.Priority.BACKGROUND != pub.priority


def test_a_reordered_message_is_refused_even_with_a_newer_stamp_a_restarted_publisher_is_not():
    from robot_stack.runtime.fault_nodes import CountSink
    from robot_stack.runtime.launch_config import InputSpec, NodeSpec
    from robot_stack.runtime.node_runner import OVERTAKEN_SPAN, NodeRunner

    ns = NodeSpec(name="sink", class_path="x", rate_hz=100.0, offset_s=0.0, cpus=(), seed=0,
                  inputs={"count": InputSpec("count", "count", 1.0)}, outputs={}, stamp_from=None, params={},
                  min_rate_hz=0.0, compute_p99_ms=None, latency_p99_ms={})
    runner = NodeRunner(ns, CountSink(Config.from_dict({}), None, 100.0), 8)

    def msg(seq: int, stamp: float) -> bytes:
        return bytes(encode(COUNT, seq, stamp, stamp, {"n": np.array([float(seq)])}))

    base = 1000
    assert runner.offer("count", msg(base, 10.0))
    # the next message (seq + 1) may carry an older stamp (computed on an older source)
    assert runner.offer("count", msg(base + 1, 9.99))
    # the one it overtook, stamped with its own tick time (newer): old
    assert not runner.offer("count", msg(base, 10.0))
    assert not runner.offer("count", msg(base + 1 - OVERTAKEN_SPAN, 10.5))
    assert runner.counters["in/count/rejected_old"] == 2
    # a restarted publisher: its seq from 0 again, its stamps newer
    assert runner.offer("count", msg(0, 11.0)) and runner.latest_seq("count") == 0
    assert runner.offer("count", msg(1, 11.01)) and not runner.offer("count", msg(0, 11.0))
