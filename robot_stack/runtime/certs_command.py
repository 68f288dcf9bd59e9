"""`robot-stack certs DIR [--hosts H ...] [--days N] [--overwrite]`: a private CA and one
certificate + key per host for `[transport] security = "tls"` (see runtime.certificates)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from robot_stack.runtime.certificates import DEFAULT_DAYS, DEFAULT_HOSTS

    parser.add_argument("directory", metavar="DIR", help="where ca.pem and <host>.pem/.key go (created if needed)")
    parser.add_argument("--hosts", nargs="+", default=list(DEFAULT_HOSTS), metavar="H",
                        help="host names (or IP addresses), one certificate each; every certificate also "
                             "names localhost and 127.0.0.1 (default: localhost)")
    parser.add_argument("--days", type=int, default=DEFAULT_DAYS, metavar="N",
                        help=f"validity of new certificates in days (default {DEFAULT_DAYS})")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing host certificates (the CA is always kept when present)")


def run(args: argparse.Namespace) -> int:
    import sys

    from robot_stack.runtime.certificates import CertificateError, ca_certificate, make_certificates

    try:
        made = make_certificates(args.directory, args.hosts, args.days, overwrite=args.overwrite)
    except CertificateError as exc:
        print(f"robot-stack certs: {exc}", file=sys.stderr)
        return 2
    print(f"CA: {ca_certificate(args.directory)}")
    for files in made:
        print(f"{files.name}: {files.certificate} {files.key}")
    return 0
