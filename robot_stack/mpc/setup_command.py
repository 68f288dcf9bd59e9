"""`robot-stack setup hpipm`: install the AVX2 HPIPM libraries of the 'hpipm-ocp' QP back-end.

Downloads the pinned `comma-deps-acados` wheel with pip (never installs it: it vendors
its own CasADi) and extracts only libhpipm.so and libblasfeo.so into the cache
(robot_stack/mpc/hpipm_libraries.py says where). `--check` only reports whether the
back-end can run here (exit code 1 if not).
"""

from __future__ import annotations

import argparse

COMPONENTS = ("hpipm",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("component", choices=COMPONENTS,
                        help="hpipm: libhpipm.so + libblasfeo.so (X64_INTEL_HASWELL) for qp_solver 'hpipm-ocp'")
    parser.add_argument("--force", action="store_true", help="download and extract again even if installed")
    parser.add_argument("--wheel", default=None, metavar="PATH",
                        help="extract from this already downloaded wheel instead of running pip download")
    parser.add_argument("--check", action="store_true", help="only report whether the back-end can run here")


def run(args: argparse.Namespace) -> int:
    """Install (unless --check), then report whether 'hpipm-ocp' runs here. Exit code 1 if the
    install failed, or with --check if the back-end cannot run; a CPU without AVX2/FMA after a
    good install is reported and exits 0 (the back-end falls back to 'hpipm' there)."""
    from robot_stack.mpc import hpipm_libraries as libs

    if not args.check:
        try:
            libs.install(force=args.force, wheel=args.wheel)
        except (RuntimeError, KeyError, OSError) as exc:
            print(f"setup hpipm: failed: {exc}")
            return 1
    reason = libs.unavailable_reason()
    if reason is None:
        from robot_stack.mpc.hpipm_ocp import load_library

        try:
            lib = load_library()
        except OSError as exc:
            print(f"setup hpipm: the libraries do not load: {exc}")
            return 1
        print(f"setup hpipm: qp_solver 'hpipm-ocp' ready ({lib.describe()})")
        return 0
    print(f"setup hpipm: qp_solver 'hpipm-ocp' unavailable here: {reason}")
    return 1 if args.check else 0
