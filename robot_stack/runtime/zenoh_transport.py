"""Zenoh sessions and key names for a process set.

The embedded default needs no router and works in a sandbox: peer mode, explicit
`tcp/127.0.0.1` listen and connect endpoints (each process listens on its own port and
connects to the launcher and to the processes started before it), multicast scouting
off. A Zenoh config file (`transport.zenoh_config`) replaces it entirely, e.g. to go
through a router or span several hosts.

Security (`[transport] security = "tls"`, see `run_security`): every endpoint is
`tls/...` and TLS is the only link protocol; each session presents its host's
certificate (robot_stack.runtime.certificates) when it listens and when it connects,
and demands one signed by the same CA from the other end (mutual TLS), so a session
without such a certificate cannot open a link. On top, Zenoh's access control denies
every message by default and allows, from and to peers presenting one of the
directory's host certificates, the nine message kinds (put, delete, query, reply,
declarations of subscribers, queryables and liveliness tokens, liveliness queries)
on the run's own keys `<prefix>/<run_id>/**` only. Zenoh checks a declaration by key
inclusion: a subscriber on `**` or `<prefix>/**` is not inside the run's keys, so it
is not announced to the other peers and receives nothing from them.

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
from pathlib import Path
from typing import Any

from robot_stack.config import ConfigError
from robot_stack.runtime.certificates import ca_certificate, host_files, host_names

# The message kinds of Zenoh 1.x's access control, all allowed on a run's own keys.
ACL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")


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


@dataclass(frozen=True)
class TlsSecurity:
    """Mutual TLS and an access-control list for every session of one run.

    `certificates`: the directory of `robot-stack certs` (ca.pem, <host>.pem, <host>.key);
    `host`: whose certificate this side presents; `subjects`: the certificate common names
    the access-control list admits (every host of the directory); `key_root`: the keys it
    admits, `<key_root>/**` (a run's `<prefix>/<run_id>`)."""

    certificates: str
    host: str
    subjects: tuple[str, ...]
    key_root: str

    def tls_json(self) -> dict[str, Any]:
        """Zenoh's `transport/link/tls` section."""
        files = host_files(self.certificates, self.host)
        return {
            "root_ca_certificate": str(ca_certificate(self.certificates)),
            "listen_certificate": str(files.certificate), "listen_private_key": str(files.key),
            "connect_certificate": str(files.certificate), "connect_private_key": str(files.key),
            "enable_mtls": True, "verify_name_on_connect": True,
        }

    def access_control_json(self) -> dict[str, Any]:
        """Zenoh's `access_control` section: deny by default; the run's keys for its hosts."""
        return {
            "enabled": True,
            "default_permission": "deny",
            "rules": [{"id": "run_keys", "permission": "allow", "flows": ["ingress", "egress"],
                       "messages": list(ACL_MESSAGES), "key_exprs": [f"{self.key_root}/**"]}],
            "subjects": [{"id": "set_hosts", "cert_common_names": list(self.subjects)}],
            "policies": [{"rules": ["run_keys"], "subjects": ["set_hosts"]}],
        }


def run_security(spec, keys: "Keys") -> TlsSecurity | None:
    """The security of one run of a launch spec (None unless `[transport] security = "tls"`).

    Checks the certificate files now, before any session opens: a missing directory, CA or
    host certificate is a ConfigError naming the launch file and `transport.certificates`
    (the files are made by `robot-stack certs`, not kept with the config, so loading the
    config does not look for them)."""
    if getattr(spec, "security", "none") != "tls":
        return None
    where = f"{spec.source}: key 'transport.certificates'"
    directory = Path(spec.certificates)
    if not directory.is_dir():
        raise ConfigError(f"{where}: directory not found: {directory} (make it with "
                          f"`robot-stack certs {directory} --hosts {spec.certificate}`)")
    ca = ca_certificate(directory)
    files = host_files(directory, spec.certificate)
    for path in (ca, files.certificate, files.key):
        if not path.is_file():
            raise ConfigError(f"{where}: file not found: {path} (`robot-stack certs {directory} --hosts "
                              f"{spec.certificate}` makes it; key 'transport.certificate' names the host)")
    return TlsSecurity(str(directory.resolve()), spec.certificate, tuple(host_names(directory)), keys.root)


def endpoint(port: int, security: TlsSecurity | None = None) -> str:
    """The loopback endpoint of a port: `tcp/127.0.0.1:PORT`, or `tls/...` with `security`."""
    return f"{'tls' if security else 'tcp'}/127.0.0.1:{port}"


def session_config(listen: list[str], connect: list[str], config_file: str | None = None,
                   lowlatency: bool = False, security: TlsSecurity | None = None):
    """A zenoh.Config: from `config_file` if given, else the embedded loopback peer config
    (with `lowlatency`, Zenoh's low-latency unicast transport, which needs QoS off; every
    session of a set must agree on it).

    With `security`, TLS is the only link protocol (a `tcp/` endpoint is a ValueError, so a
    secure set never falls back to plain TCP), with mutual authentication and the run's
    access-control list; on a `config_file` they are set over what the file says."""
    import zenoh

    if security is not None:
        plain = [e for e in list(listen) + list(connect) if not e.startswith("tls/")]
        if plain:
            raise ValueError(f"a TLS session takes tls/ endpoints only, got {plain}")
    if config_file:
        cfg = zenoh.Config.from_file(config_file)
        if security is not None:
            _secure(cfg, security)
        return cfg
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
    if security is not None:
        _secure(cfg, security)
    return cfg


def _secure(cfg, security: TlsSecurity) -> None:
    cfg.insert_json5("transport/link/protocols", json.dumps(["tls"]))
    cfg.insert_json5("transport/link/tls", json.dumps(security.tls_json()))
    cfg.insert_json5("access_control", json.dumps(security.access_control_json()))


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
        pub = session.declare_publisher(key, congestion_control=cc, priority=zenoh.Priority.REAL_TIME, express=True)
    elif data_plane == "plain":
        pub = session.declare_publisher(key, congestion_control=cc)
    else:
        raise ValueError(f"data_plane must be 'plain' or 'express', got {data_plane!r}")
    _declared[id(pub)] = (pub, session, key, data_plane)
    return pub


# How each data publisher was declared: id -> (publisher, session, key, data plane), for
# `blocking_twin` (Zenoh's publishers neither name their session nor take weak references).
_declared: dict[int, tuple[Any, Any, str, str]] = {}


def blocking_twin(pub):
    """A publisher on the key of `pub` (a `data_publisher`) that waits for the link instead of
    dropping when its queue is full, at Zenoh's BACKGROUND priority; None for any other object.

    Its own priority gives it its own queue: a put blocked on a full queue also holds up every
    put into that queue, so a blocking publisher at the data plane's priority held a control
    loop's dropping puts of valid messages for ~100 ms while a receiver stalled. Needs QoS
    (not with `[transport] lowlatency`, which has one queue for all priorities)."""
    import zenoh

    entry = _declared.get(id(pub))
    if entry is None or entry[0] is not pub:
        return None
    _, session, key, data_plane = entry
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     priority=zenoh.Priority.BACKGROUND, express=data_plane == "express")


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
