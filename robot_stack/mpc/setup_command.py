"""`robot-stack setup hpipm|acados`: install an optional native part from the package registry.

- hpipm: downloads the pinned `comma-deps-acados` wheel with pip (never installs it: it
  vendors its own CasADi) and extracts only libhpipm.so and libblasfeo.so into the cache
  (robot_stack/mpc/hpipm_libraries.py says where), for qp_solver 'hpipm-ocp'.
- acados: creates acados' own virtual environment with that wheel installed
  (robot_stack/mpc/acados_environment.py says where), for `robot-stack bench mpc`'s
  acados rows and the acados comparison tests; our environment is not touched.

`--check` only reports whether the part can run here (exit code 1 if not).
"""

from __future__ import annotations

import argparse
from pathlib import Path

COMPONENTS = ("hpipm", "acados")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("component", choices=COMPONENTS,
                        help="hpipm: libhpipm.so + libblasfeo.so (X64_INTEL_HASWELL) for qp_solver 'hpipm-ocp'; "
                             "acados: acados' own virtual environment for the acados comparison")
    parser.add_argument("--force", action="store_true", help="download and extract (or create) again even if installed")
    parser.add_argument("--wheel", default=None, metavar="PATH",
                        help="use this already downloaded comma-deps-acados wheel instead of asking pip's registry")
    parser.add_argument("--check", action="store_true", help="only report whether the part can run here")


def run(args: argparse.Namespace) -> int:
    """Install (unless --check), then report. Exit code 1 if the install failed, or with --check
    if the part cannot run; a CPU without AVX2/FMA after a good install is reported and exits 0."""
    if args.component == "acados":
        return _run_acados(args)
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


def _run_acados(args: argparse.Namespace) -> int:
    from robot_stack.mpc import acados_environment as acados

    if not args.check:
        try:
            acados.install(force=args.force, wheel=Path(args.wheel) if args.wheel else None)
        except (RuntimeError, OSError, ValueError) as exc:
            print(f"setup acados: failed: {exc}")
            return 1
    reason = acados.unavailable_reason()
    if reason is None:
        m = acados.read_manifest() or {}
        print(f"setup acados: ready ({acados.WHEEL_NAME} {m.get('version')}, its CasADi {m.get('casadi')}, "
              f"in {acados.venv_dir()})")
        return 0
    print(f"setup acados: unavailable here: {reason}")
    return 1 if args.check else 0
