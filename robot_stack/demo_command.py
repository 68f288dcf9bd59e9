"""`robot-stack demo [--duration S] [--record PATH] [--process-set door|cartpole]`: a process set, live.

door (default, the b1_z1_door scenario): B1 + Z1 pulling a door with the multi-task MPC, four processes in
real time (configs/launch/b1_z1_door.toml): MuJoCo plant (1 kHz physics, exchanging at
400 Hz), estimator 400 Hz, RTI MPC 70 Hz, whole-body QP 400 Hz; trains the multi-task model first on a fresh checkout; prints
the budget report and the door-angle tracking summary.
cartpole: the runtime's own four-process set (configs/launch/demo.toml: MuJoCo cart-pole
plant, estimator, 70 Hz planner, 400 Hz QP controller) and its inspect report.

Every node is recorded into one Rerun file; the exit code is 0 when every budget is met.
"""

from __future__ import annotations

import argparse

PROCESS_SETS = ("door", "cartpole")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="seconds of real time (default: the scenario's / launch config's)")
    parser.add_argument("--record", default=None, metavar="PATH",
                        help="where to write the .rrd recording (default: a temporary file)")
    parser.add_argument("--process-set", default="door", choices=PROCESS_SETS,
                        help="door (default): the door scenario, multi-task MPC; cartpole: the runtime's demo set")


def run(args: argparse.Namespace) -> int:
    if args.process_set == "cartpole":
        from robot_stack.runtime.demo import run_demo

        return run_demo(args.duration, args.record)
    from robot_stack.scenarios.b1_z1_door.demo import run_door_demo

    return run_door_demo(args.duration, args.record)
