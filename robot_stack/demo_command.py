"""`robot-stack demo [--duration S] [--record PATH]`: the default process set, live.

Launches the four-process set of configs/launch/demo.toml (MuJoCo plant at
1 kHz, estimator, 70 Hz planner, 400 Hz QP controller) in real time on the
wall clock, records every node into one Rerun file and prints the inspect
report against the budgets in the config. The exit code is 0 when every
budget is met. (The learning pipeline on the paper's regression problems is
`robot-stack bench learning`.)
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="seconds of real time (default: the launch config's)")
    parser.add_argument("--record", default=None, metavar="PATH",
                        help="where to write the .rrd recording (default: a temporary file)")


def run(args: argparse.Namespace) -> int:
    from robot_stack.runtime.demo import run_demo

    return run_demo(args.duration, args.record)
