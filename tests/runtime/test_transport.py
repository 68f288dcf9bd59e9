"""Zenoh transport: the embedded config, a config file, and latest-value delivery between two sessions."""

import json
import time

import numpy as np

from robot_stack.config import ConfigError, repo_configs_dir
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.messages import ANY, Schema, decode, encode
from robot_stack.runtime.zenoh_transport import (Keys, data_publisher, endpoint, free_tcp_ports, session_config,
                                                 telemetry_publisher)

STATE = Schema("test/state", 1, {"x": (4,)})


def test_embedded_config_is_loopback_peer_without_multicast():
    cfg = session_config([endpoint(7001)], [endpoint(7002)])
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7002"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False


def test_lowlatency_config_turns_the_transport_on_with_qos_off_and_delivers():
    import zenoh

    cfg = session_config([endpoint(7001)], [], lowlatency=True)
    assert json.loads(cfg.get_json("transport/unicast/lowlatency")) is True
    assert json.loads(cfg.get_json("transport/unicast/qos/enabled")) is False
    assert json.loads(session_config([endpoint(7001)], []).get_json("transport/unicast/lowlatency")) is False
    p1, p2 = free_tcp_ports(2)
    a = zenoh.open(session_config([endpoint(p1)], [], lowlatency=True))
    b = zenoh.open(session_config([endpoint(p2)], [endpoint(p1)], lowlatency=True))
    try:
        key = Keys("test", "run").data("state")
        sub = b.declare_subscriber(key, zenoh.handlers.FifoChannel(64))
        pub = data_publisher(a, key, "plain")
        time.sleep(0.3)
        sizes = (4, 300, 1000)   # a state, a plan-sized and an 8 kB message
        big = Schema("test/big", 1, {"x": (ANY,)})
        for seq, n in enumerate(sizes):
            pub.put(encode(big, seq, 0.0, 0.0, {"x": np.full(n, float(seq))}))
            time.sleep(0.002)
        got, deadline = [], time.monotonic() + 2.0
        while len(got) < len(sizes) and time.monotonic() < deadline:
            s = sub.try_recv()
            if s is not None:
                got.append(decode(big, s.payload.to_bytes()))
            time.sleep(0.001)
        assert [m.seq for m in got] == [0, 1, 2]
        assert [m["x"].size for m in got] == list(sizes) and all(np.all(m["x"] == m.seq) for m in got)
    finally:
        b.close()
        a.close()


def test_a_zenoh_config_file_replaces_the_embedded_one(tmp_path):
    path = repo_configs_dir() / "launch" / "zenoh_router_client.json5"
    cfg = session_config([endpoint(7001)], [], str(path))
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    # (a config file replaces the embedded config, low-latency switch included)
    demo = (repo_configs_dir() / "launch" / "demo.toml").read_text().replace("lowlatency = true", "lowlatency = false")
    ok = tmp_path / "with_file.toml"
    ok.write_text(demo.replace('# zenoh_config = "zenoh_router_client.json5"', f'zenoh_config = "{path}"'))
    assert load_launch_config(ok).zenoh_config == str(path)
    bad = tmp_path / "missing_file.toml"
    bad.write_text(demo.replace('# zenoh_config = "zenoh_router_client.json5"', 'zenoh_config = "nope.json5"'))
    try:
        load_launch_config(bad)
    except ConfigError as exc:
        assert "transport.zenoh_config" in str(exc) and "not found" in str(exc)
    else:
        raise AssertionError("a missing Zenoh config file must be a ConfigError")


def test_ring_channel_subscriber_sees_only_the_newest_message():
    import zenoh

    p1, p2 = free_tcp_ports(2)
    a = zenoh.open(session_config([endpoint(p1)], []))
    b = zenoh.open(session_config([endpoint(p2)], [endpoint(p1)]))
    try:
        key = Keys("test", "run").data("state")
        sub = b.declare_subscriber(key, zenoh.handlers.RingChannel(1))
        pub = a.declare_publisher(key)
        time.sleep(0.3)
        for seq in range(20):
            pub.put(encode(STATE, seq, seq * 1e-3, 0.0, {"x": np.full(4, float(seq))}))
        time.sleep(0.2)
        sample = sub.try_recv()
        msg = decode(STATE, sample.payload.to_bytes())
        assert msg.seq == 19 and np.all(msg["x"] == 19.0)  # a backlog is never read
        assert sub.try_recv() is None
    finally:
        b.close()
        a.close()


def test_latency_benchmark_runs_and_reports_every_row():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "robot_stack.bench.latency", "--count", "50", "--rate", "500",
                           "--large", "8192", "--policy", "other", "--json"],
                          cwd=root, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["machine"].startswith("machine:") and "500 Hz" in out["config"]
    rows = out["results"]
    assert set(rows) == {"one-way small (64 B)", "one-way large (8192 B)", "loop plant->controller->plant"}
    for r in rows.values():
        assert r["n"] >= 40 and 0 < r["median_us"] <= r["p99_us"] <= r["max_us"]
    assert rows["loop plant->controller->plant"]["lost"] <= 5  # a reply later than 50 ms counts as lost
    assert all(0 <= rows[k]["lost"] <= 5 for k in ("one-way small (64 B)", "one-way large (8192 B)"))
    low = subprocess.run([sys.executable, "-m", "robot_stack.bench.latency", "--count", "50", "--rate", "500",
                          "--large", "8192", "--policy", "other", "--lowlatency", "--json"],
                         cwd=root, capture_output=True, text=True, timeout=120)
    assert low.returncode == 0, low.stderr
    out = json.loads(low.stdout)
    assert "low-latency transport" in out["config"] and out["results"]["loop plant->controller->plant"]["n"] >= 40
    bad = subprocess.run([sys.executable, "-m", "robot_stack.bench.latency", "--lowlatency", "--data-plane",
                          "express"], cwd=root, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--data-plane plain" in bad.stderr


def test_express_data_and_low_priority_telemetry_publishers_deliver_in_order():
    import zenoh

    p1, p2 = free_tcp_ports(2)
    a = zenoh.open(session_config([endpoint(p1)], []))
    b = zenoh.open(session_config([endpoint(p2)], [endpoint(p1)]))
    try:
        keys = Keys("test", "run")
        data_sub = b.declare_subscriber(keys.data("state"), zenoh.handlers.FifoChannel(64))
        tel_sub = b.declare_subscriber(keys.telemetry("n"), zenoh.handlers.FifoChannel(64))
        data_pub, tel_pub = data_publisher(a, keys.data("state"), "express"), telemetry_publisher(a, keys.telemetry("n"))
        assert data_pub.priority == zenoh.Priority.REAL_TIME
        assert tel_pub.priority == zenoh.Priority.DATA_LOW
        time.sleep(0.3)
        for seq in range(10):  # paced as a 1 kHz node (back to back, DROP may drop the newest sample)
            data_pub.put(encode(STATE, seq, 0.0, 0.0, {"x": np.full(4, float(seq))}))
            tel_pub.put(bytes(5000))
            time.sleep(0.001)
        deadline = time.monotonic() + 2.0
        got, tel = [], 0
        while (not got or got[-1] != 9 or tel < 10) and time.monotonic() < deadline:
            s = data_sub.try_recv()
            if s is not None:
                got.append(decode(STATE, s.payload.to_bytes()).seq)
            if tel_sub.try_recv() is not None:
                tel += 1
            time.sleep(0.001)
        # data: in order, the newest arrives (a full link may drop an older one: congestion DROP);
        # telemetry: every batch (BLOCK)
        assert got and got == sorted(set(got)) and got[-1] == 9 and tel == 10
    finally:
        a.close()
        b.close()


def test_the_low_latency_transport_is_for_real_time_runs_only():
    from robot_stack.runtime.node_process import low_latency_transport

    spec = load_launch_config(repo_configs_dir() / "launch" / "demo.toml")
    assert spec.lowlatency is True
    assert low_latency_transport(spec, "realtime") is True
    assert low_latency_transport(spec, "lockstep") is False
    assert low_latency_transport(spec, "distributed-lockstep") is False   # its ticks need every message
    off = load_launch_config(repo_configs_dir() / "launch" / "demo.toml", ["transport.lowlatency=false"])
    assert low_latency_transport(off, "realtime") is False
