"""`robot-stack bench latency`: Zenoh one-way latency (small and large messages) and the
plant -> controller -> plant loop, between two processes on this machine (loopback only).

One-way: a second process publishes messages stamped with CLOCK_MONOTONIC (shared by all
processes of a host) at a fixed rate; this process stamps their arrival on Zenoh's receiving
thread and subtracts (messages missing when the sending time plus a margin has passed count
as lost). Loop:
this process ("plant") publishes a runtime Message at the plant rate, the second process
("controller") waits for it, decodes it, encodes a command carrying the same source stamp
and publishes it; the plant receives the reply and records now - stamp. Both use the
runtime's embedded Zenoh config (peer, explicit 127.0.0.1 endpoints, no multicast).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

_STAMP = struct.Struct("<dQ")
ONEWAY_MARGIN_S = 3.0   # wait this long past the sending time for the last one-way messages


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--count", type=int, default=2000, help="messages per measurement (default 2000)")
    parser.add_argument("--rate", type=float, default=1000.0, help="send rate in Hz (default 1000)")
    parser.add_argument("--small", type=int, default=64, help="small message size in bytes (default 64)")
    parser.add_argument("--large", type=int, default=262144, help="large message size in bytes (default 256 KiB)")
    parser.add_argument("--policy", choices=("fifo", "other"), default="fifo",
                        help="scheduling policy of both processes (SCHED_FIFO where permitted)")
    parser.add_argument("--data-plane", choices=("plain", "express"), default="plain",
                        help="plain: Zenoh's default publishers (the runtime's default, [transport] data_plane); "
                             "express: unbatched at REAL_TIME priority")
    parser.add_argument("--lowlatency", action="store_true",
                        help="Zenoh's low-latency unicast transport, QoS off ([transport] lowlatency; needs "
                             "--data-plane plain)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--role", default="main", help=argparse.SUPPRESS)
    parser.add_argument("--ports", default="", help=argparse.SUPPRESS)


def _session(listen: int, connect: int | None, lowlatency: bool):
    import zenoh

    from robot_stack.runtime.zenoh_transport import endpoint, session_config

    return zenoh.open(session_config([endpoint(listen)], [endpoint(connect)] if connect else [],
                                     lowlatency=lowlatency))


def _policy(policy: str) -> None:
    from robot_stack.runtime.realtime_clock import set_realtime_policy

    set_realtime_policy(policy, 50)


def _stats(lat_s: np.ndarray) -> dict[str, float]:
    us = lat_s * 1e6
    return {"n": int(us.size), "median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max())}


def _peer(args: argparse.Namespace) -> int:
    """The second process: publisher for the one-way runs, then the controller of the loop."""
    import zenoh

    from robot_stack.runtime.messages import Schema, decode, encode
    from robot_stack.runtime.zenoh_transport import data_publisher

    _policy(args.policy)
    mine, main_port = (int(p) for p in args.ports.split(","))
    s = _session(mine, main_port, args.lowlatency)
    go = s.declare_subscriber("bench/go", zenoh.handlers.FifoChannel(16))
    pub = data_publisher(s, "bench/oneway", args.data_plane, block=True)
    state = Schema("bench/state", 1, {"x": (4,)})
    command = Schema("bench/command", 1, {"u": (1,)})
    loop_in = s.declare_subscriber("bench/state", zenoh.handlers.FifoChannel(16))
    loop_out = data_publisher(s, "bench/command", args.data_plane)
    token = s.liveliness().declare_token("bench/peer")
    period = 1.0 / args.rate
    try:
        while True:
            cmd = json.loads(go.recv().payload.to_bytes())
            if cmd["what"] == "oneway":
                buf = bytearray(cmd["size"])
                t_next = time.monotonic()
                for i in range(cmd["count"]):
                    t_next += period
                    while time.monotonic() < t_next:
                        pass
                    _STAMP.pack_into(buf, 0, time.monotonic(), i)
                    pub.put(bytes(buf))
            elif cmd["what"] == "loop":
                u = np.zeros(1)
                for _ in range(cmd["count"]):
                    msg = decode(state, loop_in.recv().payload.to_bytes())
                    u[0] = -msg["x"][0]
                    loop_out.put(encode(command, msg.seq, msg.stamp_s, msg.wall_stamp_s, {"u": u}))
            else:
                return 0
    finally:
        token.undeclare()
        s.close()


def run(args: argparse.Namespace) -> int:
    if args.role == "peer":
        return _peer(args)
    import zenoh

    from robot_stack.machine import machine_line
    from robot_stack.runtime.messages import Schema, decode, encode
    from robot_stack.runtime.zenoh_transport import data_publisher, free_tcp_ports

    if args.count < 10 or args.rate <= 0 or args.small < _STAMP.size or args.large < _STAMP.size:
        print("bench latency: --count >= 10, --rate > 0, sizes >= 16 bytes", file=sys.stderr)
        return 2
    if args.lowlatency and args.data_plane != "plain":
        print("bench latency: --lowlatency has no QoS: use it with --data-plane plain", file=sys.stderr)
        return 2
    main_port, peer_port = free_tcp_ports(2)
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=root + (os.pathsep + os.environ["PYTHONPATH"]
                                              if os.environ.get("PYTHONPATH") else ""))
    peer = subprocess.Popen([sys.executable, "-m", "robot_stack.bench.latency", "--role", "peer",
                             "--ports", f"{peer_port},{main_port}", "--rate", str(args.rate),
                             "--policy", args.policy, "--data-plane", args.data_plane]
                            + (["--lowlatency"] if args.lowlatency else []), env=env, stdin=subprocess.DEVNULL)
    _policy(args.policy)
    s = _session(main_port, None, args.lowlatency)
    results: dict[str, dict] = {}
    try:
        alive = s.liveliness().declare_subscriber("bench/peer", zenoh.handlers.FifoChannel(4), history=True)
        alive.recv()
        go = s.declare_publisher("bench/go", congestion_control=zenoh.CongestionControl.BLOCK)
        arrivals: list[tuple[float, bytes]] = []
        all_in = threading.Event()

        def on_oneway(sample) -> None:   # stamped on Zenoh's receiving thread, as the runtime's inputs are
            arrivals.append((time.monotonic(), sample.payload.to_bytes()[:_STAMP.size]))
            if len(arrivals) >= args.count:
                all_in.set()

        oneway = s.declare_subscriber("bench/oneway", zenoh.handlers.Callback(on_oneway, indirect=False))
        state = Schema("bench/state", 1, {"x": (4,)})
        command = Schema("bench/command", 1, {"u": (1,)})
        loop_out = data_publisher(s, "bench/state", args.data_plane)
        loop_in = s.declare_subscriber("bench/command", zenoh.handlers.RingChannel(1))
        time.sleep(0.3)  # let the declarations meet
        for label, size in (("one-way small", args.small), ("one-way large", args.large)):
            arrivals.clear()
            all_in.clear()
            go.put(json.dumps({"what": "oneway", "size": size, "count": args.count}))
            # A message that never comes (lost) must not hang the benchmark: wait for the send
            # time plus a margin, then count what is missing.
            all_in.wait(args.count / args.rate + ONEWAY_MARGIN_S)
            got = list(arrivals)
            stamps = [_STAMP.unpack_from(head, 0) for _, head in got]
            lat = np.array([now - sent for (now, _), (sent, i) in zip(got, stamps) if i >= args.count // 10])
            row = _stats(lat) if lat.size else {"n": 0, "median_us": math.nan, "p99_us": math.nan, "max_us": math.nan}
            row["lost"] = args.count - len(got)
            results[f"{label} ({size} B)"] = row  # the warm-up tenth dropped
        go.put(json.dumps({"what": "loop", "count": args.count}))
        time.sleep(0.05)
        x = np.zeros(4)
        rtt = []
        lost = 0
        period = 1.0 / args.rate
        t_next = time.monotonic()
        for i in range(args.count):
            t_next += period
            while time.monotonic() < t_next:
                pass
            x[0] = i
            t_send = time.monotonic()
            loop_out.put(encode(state, i, t_send, t_send, {"x": x}))
            while True:
                sample = loop_in.try_recv()
                if sample is not None:
                    msg = decode(command, sample.payload.to_bytes())
                    if msg.seq == i:
                        rtt.append(time.monotonic() - msg.wall_stamp_s)
                        break
                if time.monotonic() - t_send > 0.05:
                    lost += 1
                    break
        results["loop plant->controller->plant"] = _stats(np.array(rtt[len(rtt) // 10:]))
        results["loop plant->controller->plant"]["lost"] = lost
        go.put(json.dumps({"what": "quit"}))
    finally:
        s.close()
        try:
            peer.wait(timeout=5)
        except subprocess.TimeoutExpired:
            peer.kill()
            peer.wait()
    config = (f"config: zenoh peer tcp/127.0.0.1, multicast scouting off, {args.count} messages at {args.rate:g} Hz "
              f"per row (first tenth dropped), policy {args.policy}, data plane {args.data_plane}, "
              f"{'low-latency transport (QoS off)' if args.lowlatency else 'default transport'}, 2 processes")
    if args.json:
        print(json.dumps({"machine": machine_line(), "config": config, "results": results}, indent=1))
        return 0
    print(machine_line())
    print(config)
    print(f"{'measurement':<36} {'median us':>10} {'p99 us':>10} {'max us':>10} {'n':>6}")
    for label, r in results.items():
        extra = f"  lost {r['lost']}" if "lost" in r else ""
        print(f"{label:<36} {r['median_us']:>10.1f} {r['p99_us']:>10.1f} {r['max_us']:>10.1f} {r['n']:>6}{extra}")
    return 0


if __name__ == "__main__":
    _p = argparse.ArgumentParser(prog="robot-stack bench latency")
    add_arguments(_p)
    sys.exit(run(_p.parse_args()))
