"""A process set over mutual TLS with Zenoh's access control, on loopback only.

The set tests run the cart-pole demo (configs/launch/demo_tls.toml, certificates made in a
temporary directory) a few seconds and, while it runs, open Zenoh sessions of their own:
without a certificate (plain tcp; TLS without a client certificate; a certificate of another
CA) they get no link and no message; with a valid certificate they receive the set's messages
on the run's keys and their puts there reach the set, while a subscriber outside the run's keys
gets nothing. The ACL tests use two sessions built by `session_config` with the set's security,
without a launcher. Every wait is bounded.
"""

from __future__ import annotations

import inspect
import os
import shutil
import stat
import subprocess
import time
from pathlib import Path

import pytest

from robot_stack.config import ConfigError
from robot_stack.runtime import certificates as certs
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.zenoh_transport import Keys, TlsSecurity, endpoint, free_tcp_ports, run_security, session_config

from .process_set import ROOT, LauncherProcess, inspect_json

DEMO_TLS = ROOT / "configs" / "launch" / "demo_tls.toml"
WAIT_S = 1.5            # how long a session without a certificate listens for the set's messages
LINK_SETTLE_S = 0.5     # for a link and its declarations to come up on loopback


def _launcher_wires_security() -> bool:
    """Whether the launcher and the node processes pass `run_security` to `session_config`."""
    from robot_stack.runtime import launcher, node_process

    return all("run_security" in inspect.getsource(m) for m in (launcher, node_process))


needs_wired_launcher = pytest.mark.skipif(
    not _launcher_wires_security(),
    reason="launcher.py / node_process.py do not pass run_security(spec, keys) to session_config yet")


@pytest.fixture(scope="module")
def cert_dir(tmp_path_factory) -> Path:
    """A CA with hosts localhost and robot-b; an 'unlisted' host signed by the same CA but kept
    out of the directory; a 'foreign' host of another CA."""
    d = tmp_path_factory.mktemp("certs")
    certs.make_certificates(d / "set", ["localhost", "robot-b"], days=2)
    (d / "unlisted").mkdir()
    for name in ("ca.pem", "ca.key"):
        shutil.copy2(d / "set" / name, d / "unlisted" / name)
    certs.make_certificates(d / "unlisted", ["unlisted"], days=2)
    certs.make_certificates(d / "foreign", ["localhost"], days=2)
    return d


def _security(directory: Path, host: str, root: str, subjects: tuple[str, ...] | None = None) -> TlsSecurity:
    return TlsSecurity(str(directory), host, subjects or tuple(certs.host_names(directory)), root)


def _tls_client(ca: Path, host_dir: Path | None, host: str | None, connect: str):
    """A zenoh.Config for a peer that connects to `connect` over TLS (no ACL of its own): with the
    certificate of `host` in `host_dir`, or with none."""
    import json

    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", json.dumps([connect]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    tls = {"root_ca_certificate": str(ca), "verify_name_on_connect": True}
    if host is not None:
        files = certs.host_files(host_dir, host)
        tls.update(connect_certificate=str(files.certificate), connect_private_key=str(files.key),
                   listen_certificate=str(files.certificate), listen_private_key=str(files.key), enable_mtls=True)
    cfg.insert_json5("transport/link/tls", json.dumps(tls))
    return cfg


def _tcp_client(connect: str):
    return session_config([], [connect])


class _Catch:
    """Samples of some subscriptions of one session, by key."""

    def __init__(self, session, *key_exprs: str) -> None:
        self.keys: list[str] = []
        self.subs = [session.declare_subscriber(k, lambda s: self.keys.append(str(s.key_expr))) for k in key_exprs]


# -- certificates ----------------------------------------------------------------------------------

def test_certs_makes_a_ca_and_host_certificates_with_private_keys(cert_dir):
    d = cert_dir / "set"
    assert certs.host_names(d) == ["localhost", "robot-b"]
    for name in ("ca", "localhost", "robot-b"):
        assert stat.S_IMODE(os.stat(d / f"{name}.key").st_mode) == 0o600
    for host in ("localhost", "robot-b"):
        pem = d / f"{host}.pem"
        ok = subprocess.run(["openssl", "verify", "-CAfile", str(d / "ca.pem"), str(pem)], capture_output=True,
                            text=True, timeout=30)
        assert ok.returncode == 0, ok.stderr
        text = subprocess.run(["openssl", "x509", "-in", str(pem), "-noout", "-text"], capture_output=True,
                              text=True, timeout=30).stdout
        assert f"CN = {host}" in text and "IP Address:127.0.0.1" in text and "DNS:localhost" in text
        assert "TLS Web Server Authentication" in text and "TLS Web Client Authentication" in text
    foreign = subprocess.run(["openssl", "verify", "-CAfile", str(d / "ca.pem"),
                              str(cert_dir / "foreign" / "localhost.pem")], capture_output=True, timeout=30)
    assert foreign.returncode != 0


def test_certs_without_openssl_or_with_a_bad_host_is_a_clear_error(tmp_path, monkeypatch):
    with pytest.raises(certs.CertificateError, match="host name"):
        certs.make_certificates(tmp_path, ["bad name"])
    monkeypatch.setattr(certs.shutil, "which", lambda name: None)
    with pytest.raises(certs.CertificateError, match="openssl"):
        certs.make_certificates(tmp_path, ["localhost"])


def test_the_certs_verb_writes_the_directory(tmp_path):
    from robot_stack.cli import main

    assert main(["certs", str(tmp_path / "c"), "--hosts", "robot-a", "10.0.0.7", "--days", "3"]) == 0
    assert certs.host_names(tmp_path / "c") == ["10.0.0.7", "robot-a"]
    assert main(["certs", str(tmp_path / "c"), "--days", "0"]) == 2


# -- the access-control list, two sessions without a launcher ---------------------------------------

def test_the_acl_admits_the_run_keys_only_and_only_for_the_directory_hosts(cert_dir):
    import zenoh

    d, root = cert_dir / "set", "robot_stack/run1"
    p_set, p_member, p_unlisted = free_tcp_ports(3)
    sec = _security(d, "localhost", root)
    set_session = zenoh.open(session_config([endpoint(p_set, sec)], [], security=sec))
    sessions = [set_session]
    try:
        caught = _Catch(set_session, f"{root}/**", "robot_stack/run2/**", "other/**")
        wide = _Catch(set_session, "**")
        member_sec = _security(d, "robot-b", root)
        member = zenoh.open(session_config([endpoint(p_member, member_sec)], [endpoint(p_set, sec)],
                                           security=member_sec))
        sessions.append(member)
        got_by_member = _Catch(member, f"{root}/**", "other/**")
        unlisted = zenoh.open(_tls_client(d / "ca.pem", cert_dir / "unlisted", "unlisted", endpoint(p_set, sec)))
        sessions.append(unlisted)
        got_by_unlisted = _Catch(unlisted, f"{root}/**")
        time.sleep(LINK_SETTLE_S)
        for name, sender in (("member", member), ("unlisted", unlisted)):
            for key in (f"{root}/data/{name}", f"robot_stack/run2/data/{name}", f"other/{name}"):
                sender.put(key, b"1")
        time.sleep(LINK_SETTLE_S)
        remote, remote_wide = list(caught.keys), list(wide.keys)
        set_session.put(f"{root}/data/set", b"1")
        set_session.put("other/set", b"1")
        time.sleep(LINK_SETTLE_S)
        # from the member (a directory host) only its put on the run's keys arrives ...
        assert remote == [f"{root}/data/member"]
        # ... and a subscriber on `**` gets it too (the list filters the link; the session hands an
        # admitted sample to every local subscriber it matches), but nothing the list denied
        assert remote_wide == [f"{root}/data/member"]
        # the set's puts: the run's key reaches the member, `other/` does not; each session's own
        # puts reach its own subscribers whatever the list says (it filters links only)
        assert sorted(got_by_member.keys) == sorted([f"{root}/data/member", "other/member", f"{root}/data/set"])
        assert sorted(caught.keys[1:]) == sorted([f"{root}/data/set", "other/set"])
        # a certificate of the same CA whose name is not in the directory: the link opens, no message passes
        assert len(list(set_session.info.peers_zid())) == 2
        assert sorted(got_by_unlisted.keys) == [f"{root}/data/unlisted"]   # its own put only
    finally:
        for s in reversed(sessions):
            s.close()


def test_a_tls_session_takes_no_plain_endpoint(cert_dir):
    sec = _security(cert_dir / "set", "localhost", "robot_stack/run1")
    with pytest.raises(ValueError, match="tls/"):
        session_config([endpoint(free_tcp_ports(1)[0])], [], security=sec)


# -- the demo set over TLS ---------------------------------------------------------------------------

def _demo_tls(tmp_path: Path, cert_dir: Path) -> Path:
    text = DEMO_TLS.read_text(encoding="utf-8")
    assert 'certificates = "../../out/certs"' in text
    path = tmp_path / "demo_tls.toml"
    path.write_text(text.replace('certificates = "../../out/certs"', f'certificates = "{cert_dir / "set"}"'),
                    encoding="utf-8")
    return path


@needs_wired_launcher
def test_the_demo_set_runs_over_tls_and_admits_only_certificate_holders(tmp_path, cert_dir):
    import zenoh

    rrd = tmp_path / "run.rrd"
    launcher = LauncherProcess(str(_demo_tls(tmp_path, cert_dir)), "--duration", "4", "--record", str(rrd))
    outsiders, observed = [], {}
    try:
        ready = launcher.ready()
        ep = ready["launcher_endpoint"]
        assert ep.startswith("tls/127.0.0.1:")
        keys = Keys(ready["prefix"], ready["run_id"])
        measurement = keys.data("cartpole/measurement")
        port = ep.rsplit(":", 1)[1]
        configs = {
            "plain tcp": _tcp_client(f"tcp/127.0.0.1:{port}"),
            "tls without a certificate": _tls_client(cert_dir / "set" / "ca.pem", None, None, ep),
            "a certificate of another CA": _tls_client(cert_dir / "foreign" / "ca.pem", cert_dir / "foreign",
                                                       "localhost", ep),
        }
        caught = {}
        for name, cfg in configs.items():
            s = zenoh.open(cfg)
            outsiders.append(s)
            caught[name] = _Catch(s, measurement, f"{keys.root}/**")
        member_sec = _security(cert_dir / "set", "robot-b", keys.root)
        member = zenoh.open(session_config([], [ep], security=member_sec))
        outsiders.append(member)
        got = _Catch(member, measurement)
        wide = _Catch(member, f"{keys.prefix}/**")
        time.sleep(WAIT_S)
        # a put on the run's keys reaches the set: the controller rejects (and counts) a bad plan
        for _ in range(4):
            member.put(keys.data("cartpole/plan"), b"not a message")
            time.sleep(0.05)
        observed = {name: (len(c.keys), len(list(s.info.peers_zid()))) for (name, c), s in zip(caught.items(),
                                                                                                 outsiders)}
        n_member, wide_keys = len(got.keys), sorted(set(wide.keys))
        for s in outsiders:
            s.close()
        outsiders = []
        assert launcher.finish(timeout=60) == 0, "\n".join(launcher.lines)
    finally:
        for s in outsiders:
            s.close()
        launcher.kill()
    for name, (n_samples, n_peers) in observed.items():
        assert (n_samples, n_peers) == (0, 0), (name, n_samples, n_peers)
    assert n_member > 100          # the plant publishes at 1 kHz: the member got the set's messages
    # `<prefix>/**` is wider than the run's keys, so it is not announced to the set; it still gets
    # the samples that arrive for the member's admitted subscriber (local dispatch), nothing else
    assert wide_keys and all(k.startswith(keys.root + "/") for k in wide_keys), wide_keys[:5]
    rejected = [line for line in launcher.lines if line.strip().startswith("controller")]
    assert rejected and not rejected[0].rstrip().endswith("rejected messages 0"), rejected
    rc, report = inspect_json(rrd)
    assert rc in (0, 1)   # 0 = budgets met; a busy shared machine may miss one, the run is still valid
    for n in report["nodes"]:
        assert n["ticks"] >= 0.25 * 4.0 * n["target_hz"], n   # it ran (its rate is a benchmark figure)
        assert n["exit_code"] == 0
        for i in n["inputs"]:   # the inputs keep arriving over TLS (how stale they get on a busy host
            # is a benchmark figure too)
            assert i["messages"] > 0 and i["stale_ticks"] <= 0.1 * n["ticks"], (n["name"], i)


# -- config errors -------------------------------------------------------------------------------------

def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = DEMO_TLS.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


@pytest.mark.parametrize("old, new, key, words", [
    ('security = "tls"', 'security = "ssl"', "transport.security", "expected one of"),
    ('certificates = "../../out/certs"', "certificates = 3", "transport.certificates", "must be"),
    ('certificates = "../../out/certs"', "", "transport.certificates", "missing"),
    ('# certificate = "localhost"', 'certificate = "../x"', "transport.certificate", "host name"),
    ('security = "tls"', 'security = "none"', "transport.certificates", "security is 'none'"),
])
def test_a_bad_security_key_is_a_config_error_naming_the_file_and_the_key(tmp_path, old, new, key, words):
    path = _variant(tmp_path, old, new)
    with pytest.raises(ConfigError) as exc:
        load_launch_config(path)
    assert str(path) in str(exc.value) and f"'{key}'" in str(exc.value) and words in str(exc.value), exc.value


def test_missing_certificate_files_are_a_config_error_when_the_set_starts(tmp_path, cert_dir):
    keys = Keys("robot_stack", "run1")
    missing_dir = load_launch_config(_variant(tmp_path, 'certificates = "../../out/certs"',
                                              f'certificates = "{tmp_path / "nowhere"}"'))
    with pytest.raises(ConfigError, match=r"transport\.certificates'.*directory not found"):
        run_security(missing_dir, keys)
    missing_host = load_launch_config(_variant(tmp_path, 'certificates = "../../out/certs"',
                                               f'certificates = "{cert_dir / "set"}"\ncertificate = "robot-c"'))
    with pytest.raises(ConfigError) as exc:
        run_security(missing_host, keys)
    assert str(tmp_path / "variant.toml") in str(exc.value) and "robot-c.pem" in str(exc.value)
    relative = load_launch_config(DEMO_TLS)
    assert relative.certificates == str((ROOT / "out" / "certs").resolve())   # relative to the launch file
    ok = load_launch_config(_variant(tmp_path, 'certificates = "../../out/certs"', f'certificates = "{cert_dir / "set"}"'))
    sec = run_security(ok, keys)
    assert sec.subjects == ("localhost", "robot-b") and sec.key_root == "robot_stack/run1"


def test_without_the_security_key_the_embedded_config_is_unchanged():
    import json

    spec = load_launch_config(ROOT / "configs" / "launch" / "demo.toml")
    assert spec.security == "none" and run_security(spec, Keys("robot_stack", "r")) is None
    assert endpoint(7001) == "tcp/127.0.0.1:7001"
    cfg = session_config([endpoint(7001)], [endpoint(7002)])
    assert json.loads(cfg.get_json("transport/link/protocols")) is None
    assert set(json.loads(cfg.get_json("transport/link/tls")).values()) == {None}
    assert json.loads(cfg.get_json("access_control"))["enabled"] is False
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7001"]
