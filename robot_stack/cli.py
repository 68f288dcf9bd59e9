"""The `robot-stack` command line: one verb per user job.

Each verb lives in its own module, imported only when the verb runs, so that
`robot-stack --help` stays fast and a verb's heavy dependencies (MuJoCo, Zenoh,
a C compiler) are touched only by the verbs that need them. A verb module
provides `add_arguments(parser)` and `run(args) -> int` (the exit code).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from robot_stack import __version__

# verb -> (module, one-line help). Add a verb by adding a line here.
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("robot_stack.learning.train_command", "fit an error model from task-data files (TOML config)"),
    "bench": ("robot_stack.bench.command", "run a benchmark and print its figures and the machine"),
    "demo": ("robot_stack.demo_command", "run the default demo and print its report"),
    "run": ("robot_stack.scenarios.run_command", "one closed-loop run of a robot scenario with a chosen controller"),
    "collect": ("robot_stack.scenarios.collect_command", "collect training task data of a scenario under the nominal controller"),
    "launch": ("robot_stack.runtime.launch_command", "run a process set from a launch TOML (real time or lockstep)"),
    "certs": ("robot_stack.runtime.certs_command", "make a private CA and a certificate per host for a set over TLS"),
    "inspect": ("robot_stack.runtime.inspect_command", "per-node timing of a recording against its budgets"),
    "experiment": ("robot_stack.experiments.command", "run a paper protocol (list | NAME) and write its results"),
    "report": ("robot_stack.experiments.report", "one markdown report of every experiment's records beside the paper's numbers"),
    "setup": ("robot_stack.mpc.setup_command", "install an optional native part (hpipm: the AVX2 HPIPM of qp_solver 'hpipm-ocp'; acados: its own environment for the comparison)"),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered verb."""
    parser = argparse.ArgumentParser(
        prog="robot-stack",
        description="Bayesian multi-task learning MPC for mobile manipulation.",
    )
    parser.add_argument("--version", action="version", version=f"robot-stack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module_name)
        # Argument definitions are cheap to import: each verb module keeps heavy
        # imports inside its run().
        importlib.import_module(module_name).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of `robot-stack`; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
