"""Zenoh sessions and key names for a process set.

The embedded default needs no router and works in a sandbox: peer mode, explicit
`tcp/127.0.0.1` listen and connect endpoints (each process listens on its own port and
connects to the launcher and to the processes started before it), multicast scouting
off. A Zenoh config file (`transport.zenoh_config`) replaces it entirely, e.g. to go
through a router or span several hosts.

Keys, under `<prefix>/<run_id>/`:
    data/<topic>         node messages (latest value: subscribers use RingChannel(1))
    hb/<node>            heartbeats from each control loop
    alive/<node>         liveliness tokens (vanish within milliseconds when a process dies)
    telemetry/<node>     timing batches for the recorder
    event/<node>         warnings, errors with tracebacks, final counters (JSON)
    ctl/start, ctl/stop  launcher commands; ctl/tick/<node>, ctl/done/<node> in distributed lockstep
"""

from __future__ import annotations

import json
import socket
from dataclasses import dataclass


def free_tcp_ports(n: int) -> list[int]:
    """`n` distinct free TCP ports on 127.0.0.1 (bound then released)."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def session_config(listen: list[str], connect: list[str], config_file: str | None = None,
                   lowlatency: bool = False):
    """A zenoh.Config: from `config_file` if given, else the embedded loopback peer config
    (with `lowlatency`, Zenoh's low-latency unicast transport, which needs QoS off; every
    session of a set must agree on it)."""
    import zenoh

    if config_file:
        return zenoh.Config.from_file(config_file)
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    # Zenoh 1.x puts messages over 3 kB through a 16 MB shared-memory pool by default; the
    # pool is built and zeroed at the first such put (thousands of page faults and several ms
    # of CPU inside one control tick) and needs a watchdog thread in every process. Our
    # messages are at most tens of kB on loopback, where a copy costs microseconds
    # (docs/platform-notes.md, "Runtime: Zenoh").
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    if lowlatency:
        cfg.insert_json5("transport/unicast/lowlatency", "true")
        cfg.insert_json5("transport/unicast/qos/enabled", "false")
    return cfg


def data_publisher(session, key: str, data_plane: str, block: bool = False):
    """A publisher of the control data plane (sensors, estimates, plans, commands), as the
    launch config's `[transport] data_plane` says: "plain" is Zenoh's default publisher,
    "express" sends each message at once (no batching with other messages) at Zenoh's
    REAL_TIME priority, so it overtakes telemetry batches and heartbeats queued on the same
    link. `block` waits for the link instead of dropping when its queue is full (the
    benchmark's one-way runs)."""
    import zenoh

    cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
    if data_plane == "express":
        return session.declare_publisher(key, congestion_control=cc, priority=zenoh.Priority.REAL_TIME, express=True)
    if data_plane == "plain":
        return session.declare_publisher(key, congestion_control=cc)
    raise ValueError(f"data_plane must be 'plain' or 'express', got {data_plane!r}")


def telemetry_publisher(session, key: str):
    """A publisher of telemetry batches (large, 10 Hz, must arrive): blocking, at DATA_LOW
    priority, batched, below the data plane."""
    import zenoh

    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     priority=zenoh.Priority.DATA_LOW)


@dataclass(frozen=True)
class Keys:
    """Key expressions of one run."""

    prefix: str
    run_id: str

    @property
    def root(self) -> str:
        return f"{self.prefix}/{self.run_id}"

    def data(self, topic: str) -> str:
        return f"{self.root}/data/{topic}"

    def heartbeat(self, node: str = "*") -> str:
        return f"{self.root}/hb/{node}"

    def alive(self, node: str = "*") -> str:
        return f"{self.root}/alive/{node}"

    def telemetry(self, node: str = "*") -> str:
        return f"{self.root}/telemetry/{node}"

    def event(self, node: str = "*") -> str:
        return f"{self.root}/event/{node}"

    def ctl(self, what: str) -> str:
        return f"{self.root}/ctl/{what}"

    @staticmethod
    def last(key: str) -> str:
        """The last segment of a key (the node name for hb/alive/telemetry/event keys)."""
        return key.rsplit("/", 1)[1]
