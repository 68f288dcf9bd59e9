"""A private certificate authority and one certificate per host, for Zenoh's mutual TLS.

Made with the `openssl` command line (run as a subprocess, nothing fetched from the
network): the `cryptography` package is not a dependency of robot_stack and is not
installed in its environment, while OpenSSL ships with every Linux this stack runs on.
When `openssl` is missing, `make_certificates` raises a CertificateError that says so.

What a directory holds after `robot-stack certs DIR --hosts robot-a robot-b`:

    ca.pem, ca.key              the private CA (self-signed; its key signs nothing else)
    robot-a.pem, robot-a.key    robot-a's certificate (common name "robot-a"), signed by the CA
    robot-b.pem, robot-b.key    ...

Each host certificate serves both ends of a TLS link (extended key usages serverAuth and
clientAuth): a session presents it when it listens and when it connects. Its subject
alternative names are the host name (a DNS name, or an IP address if it parses as one)
plus `localhost` and `127.0.0.1`, because every process set also meshes on loopback. Keys
are EC P-256 and written with mode 0600; certificates with 0644.
"""

from __future__ import annotations

import ipaddress
import os
import re
import secrets
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

CA_NAME = "ca"
DEFAULT_HOSTS = ("localhost",)
DEFAULT_DAYS = 365
LOOPBACK_NAMES = ("localhost", "127.0.0.1")
_HOST_NAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")
_OPENSSL_TIMEOUT_S = 60.0


class CertificateError(RuntimeError):
    """A certificate could not be made (no openssl, a bad host name, an openssl failure)."""


@dataclass(frozen=True)
class HostFiles:
    """The certificate and key of one host in a certificate directory."""

    name: str
    certificate: Path
    key: Path


def host_files(directory: str | os.PathLike, host: str) -> HostFiles:
    """Where `host`'s certificate and key live in `directory` (whether or not they exist)."""
    d = Path(directory)
    return HostFiles(host, d / f"{host}.pem", d / f"{host}.key")


def ca_certificate(directory: str | os.PathLike) -> Path:
    """The CA certificate of a certificate directory."""
    return Path(directory) / f"{CA_NAME}.pem"


def host_names(directory: str | os.PathLike) -> list[str]:
    """The hosts that have a certificate in `directory` (sorted; not the CA). A host's key need
    not be there: each machine keeps only its own key beside every host's certificate."""
    return sorted(p.stem for p in Path(directory).glob("*.pem") if p.stem != CA_NAME)


def check_host_name(host: str) -> str:
    """`host` if it can name a certificate file and a subject alternative name; else CertificateError."""
    if host == CA_NAME or not _HOST_NAME.match(host) or ".." in host:
        raise CertificateError(f"host name {host!r}: use letters, digits, '.' and '-' (not {CA_NAME!r})")
    return host


def _subject_alt_names(host: str) -> str:
    names = []
    for name in dict.fromkeys((host, *LOOPBACK_NAMES)):
        try:
            ipaddress.ip_address(name)
            names.append(f"IP:{name}")
        except ValueError:
            names.append(f"DNS:{name}")
    return ",".join(names)


def _openssl() -> str:
    exe = shutil.which("openssl")
    if exe is None:
        raise CertificateError("the `openssl` command is not on PATH (install the openssl package, e.g. "
                               "`apt-get install openssl`); it makes the CA and the host certificates")
    return exe


def _run(exe: str, *args: str) -> None:
    try:
        subprocess.run([exe, *args], check=True, capture_output=True, text=True, stdin=subprocess.DEVNULL,
                       timeout=_OPENSSL_TIMEOUT_S)
    except subprocess.CalledProcessError as exc:
        raise CertificateError(f"openssl {args[0]} failed (exit {exc.returncode}): {exc.stderr.strip()}") from exc
    except subprocess.TimeoutExpired as exc:
        raise CertificateError(f"openssl {args[0]} did not finish within {_OPENSSL_TIMEOUT_S} s") from exc


def _new_key(exe: str, path: Path) -> None:
    """An EC P-256 private key at `path`, created with mode 0600 before any byte is written."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.close(fd)
    os.chmod(path, 0o600)
    _run(exe, "genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out", str(path))
    os.chmod(path, 0o600)


def make_certificates(directory: str | os.PathLike, hosts: list[str] | tuple[str, ...] = DEFAULT_HOSTS,
                      days: int = DEFAULT_DAYS, *, overwrite: bool = False) -> list[HostFiles]:
    """Write a CA and a certificate + key per host into `directory` (created if needed).

    An existing CA is reused (so a host can be added later and still trust the others);
    an existing host certificate is kept unless `overwrite`. Returns every host's files."""
    if not isinstance(days, int) or days < 1:
        raise CertificateError(f"days must be a whole number >= 1, got {days!r}")
    hosts = [check_host_name(h) for h in dict.fromkeys(hosts)]
    if not hosts:
        raise CertificateError("no host names given")
    exe = _openssl()
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ca_pem, ca_key = ca_certificate(d), d / f"{CA_NAME}.key"
    if not (ca_pem.is_file() and ca_key.is_file()):
        _new_key(exe, ca_key)
        _run(exe, "req", "-x509", "-new", "-key", str(ca_key), "-sha256", "-days", str(days),
             "-subj", "/O=robot_stack/CN=robot_stack private CA", "-out", str(ca_pem),
             "-addext", "basicConstraints=critical,CA:TRUE,pathlen:0",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign")
        os.chmod(ca_pem, 0o644)
    out = []
    for host in hosts:
        files = host_files(d, host)
        if files.certificate.is_file() and files.key.is_file() and not overwrite:
            out.append(files)
            continue
        _new_key(exe, files.key)
        with tempfile.TemporaryDirectory(prefix="robot_stack_certs_") as tmp:
            csr, ext = Path(tmp) / "host.csr", Path(tmp) / "host.ext"
            _run(exe, "req", "-new", "-key", str(files.key), "-subj", f"/O=robot_stack/CN={host}", "-out", str(csr))
            ext.write_text("basicConstraints=critical,CA:FALSE\n"
                           "keyUsage=critical,digitalSignature,keyEncipherment\n"
                           "extendedKeyUsage=serverAuth,clientAuth\n"
                           f"subjectAltName={_subject_alt_names(host)}\n", encoding="utf-8")
            _run(exe, "x509", "-req", "-in", str(csr), "-CA", str(ca_pem), "-CAkey", str(ca_key),
                 "-set_serial", f"0x{secrets.token_hex(16)}",
                 "-sha256", "-days", str(days), "-extfile", str(ext), "-out", str(files.certificate))
        os.chmod(files.certificate, 0o644)
        out.append(files)
    return out
