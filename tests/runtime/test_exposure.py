"""Exposure: with the embedded Zenoh config every process of a set (the launcher's and each
node's) listens on 127.0.0.1 only and binds no UDP socket (multicast scouting is off, so no
0.0.0.0 or multicast-group socket). Read from /proc while the cart-pole demo set runs a few
seconds; no psutil or ss needed."""

from __future__ import annotations

import ipaddress
import os
import socket
import time
from pathlib import Path

from .process_set import DEMO, LauncherProcess, pid_alive

TCP_LISTEN = "0A"
LOOPBACK = {ipaddress.ip_address("127.0.0.1"), ipaddress.ip_address("::1")}


def _address(hex_addr: str) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    """An address of /proc/net/{tcp,udp}[6]: host-order 32-bit words in hex, then the port."""
    host, port = hex_addr.split(":")
    raw = b"".join(bytes.fromhex(host[i:i + 8])[::-1] for i in range(0, len(host), 8))
    ip = ipaddress.ip_address(raw)
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip, int(port, 16)


def socket_inodes(pid: int) -> set[int]:
    out = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in os.listdir(fd_dir):
        try:
            target = os.readlink(fd_dir / fd)
        except OSError:
            continue   # closed meanwhile
        if target.startswith("socket:["):
            out.add(int(target[8:-1]))
    return out


def bound_sockets(pid: int) -> set[tuple[str, str, int, bool]]:
    """(protocol, local address, port, listening) of every TCP listener and every bound UDP
    socket the process holds (TCP connections are not listed: their local end is a peer's)."""
    inodes = socket_inodes(pid)
    out = set()
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            fields = line.split()
            if int(fields[9]) not in inodes:
                continue
            ip, port = _address(fields[1])
            listening = fields[3] == TCP_LISTEN
            if proto.startswith("udp") or listening:
                out.add((proto, str(ip), port, listening))
    return out


def exposed(sockets: set[tuple[str, str, int, bool]]) -> list[tuple[str, str, int, bool]]:
    """The sockets reachable from outside this host: bound to any address but loopback."""
    return sorted(s for s in sockets if ipaddress.ip_address(s[1]) not in LOOPBACK)


def test_the_socket_reader_sees_a_wildcard_and_a_loopback_listener():
    wide, local, udp = (socket.socket(socket.AF_INET, t) for t in (socket.SOCK_STREAM, socket.SOCK_STREAM,
                                                                    socket.SOCK_DGRAM))
    try:
        wide.bind(("0.0.0.0", 0))
        wide.listen()
        local.bind(("127.0.0.1", 0))
        local.listen()
        udp.bind(("0.0.0.0", 0))
        seen = bound_sockets(os.getpid())
        ports = {s[2]: s for s in seen}
        assert ports[wide.getsockname()[1]] == ("tcp", "0.0.0.0", wide.getsockname()[1], True)
        assert ports[local.getsockname()[1]] == ("tcp", "127.0.0.1", local.getsockname()[1], True)
        assert ports[udp.getsockname()[1]][:2] == ("udp", "0.0.0.0")
        flagged = {s[2] for s in exposed(seen)}
        assert {wide.getsockname()[1], udp.getsockname()[1]} <= flagged
        assert local.getsockname()[1] not in flagged
    finally:
        for s in (wide, local, udp):
            s.close()


def test_every_process_of_a_running_set_listens_on_loopback_only():
    launcher = LauncherProcess(str(DEMO), "--duration", "3")
    seen: dict[int, set] = {}
    try:
        ready = launcher.ready(timeout=60)
        pids = [launcher.proc.pid, *dict.fromkeys(ready["pids"].values())]
        give_up = time.monotonic() + 2.5
        while time.monotonic() < give_up:   # sockets of the whole run, sampled every 0.25 s
            for pid in pids:
                if pid_alive(pid):
                    try:
                        seen.setdefault(pid, set()).update(bound_sockets(pid))
                    except FileNotFoundError:
                        pass   # exited meanwhile
            time.sleep(0.25)
        assert launcher.finish(timeout=60) == 0, "\n".join(launcher.lines)
    finally:
        launcher.kill()
    assert set(seen) == set(pids)
    for pid in pids:
        tcp = [s for s in seen[pid] if s[0].startswith("tcp")]
        assert tcp, (pid, seen[pid])   # each session listens on its endpoint
        assert not exposed(seen[pid]), (pid, exposed(seen[pid]))
        assert not [s for s in seen[pid] if s[0].startswith("udp")], (pid, seen[pid])   # no scouting socket
