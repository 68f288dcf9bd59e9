"""`robot-stack bench NAME`: dispatch to one benchmark module.

A benchmark module provides `add_arguments(parser)` and `run(args) -> int`, like a
CLI verb; register it in BENCHMARKS.
"""

from __future__ import annotations

import argparse
import importlib

# name -> (module, one-line help)
BENCHMARKS: dict[str, tuple[str, str]] = {
    "learning": ("robot_stack.bench.learning", "error-model training and Kalman adaptation on the paper's regression problems"),
    "scenes": ("robot_stack.bench.scenes", "cost of one mj_step and one plant step for each MuJoCo scene"),
    "dynamics": ("robot_stack.bench.dynamics", "code-generated CasADi forward dynamics / crba / rnea vs Pinocchio's, per call"),
    "jitter": ("robot_stack.bench.jitter", "wake-up lateness of a periodic SCHED_FIFO loop on each CPU: the machine's own share of deadline misses"),
    "latency": ("robot_stack.bench.latency", "Zenoh one-way latency (small/large messages) and the plant->controller->plant loop"),
    "estimation": ("robot_stack.bench.estimation", "one tick of the base estimator, the acceleration filter and the error measurement"),
    "mpc": ("robot_stack.bench.mpc", "RTI MPC (HPIPM, proxsuite) vs Ipopt and sqpmethod on three OCPs at N = 10..80"),
    "b1_z1_load": ("robot_stack.bench.b1_z1_load", "RTI step of the quadruped load-carrying MPC in its lockstep closed loop"),
    "ballbot": ("robot_stack.bench.ballbot", "the ballbot MPC's RTI step (8-DoF full dynamics, N = 30) in its lockstep closed loop"),
    "wbc": ("robot_stack.bench.wbc", "whole-body QP per-tick cost (Pinocchio, build, solve) in a MuJoCo closed loop, with/without self-collision rows"),
    "realtime": ("robot_stack.bench.realtime", "launch configs run alternately N times in real time: in how many runs every budget was met"),
    "faults": ("robot_stack.bench.faults", "the door process set in real time with one node killed or stopped per run: detection, fallback, base height drop, fall"),
    "soak": ("robot_stack.bench.soak", "the door process set in real time for a long run (door opening and closing): RSS growth and per-minute compute drift per process"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    for name, (module_name, help_text) in BENCHMARKS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_bench_module=module_name)
        importlib.import_module(module_name).add_arguments(p)


def run(args: argparse.Namespace) -> int:
    return int(importlib.import_module(args._bench_module).run(args) or 0)
