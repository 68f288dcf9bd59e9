"""`robot-stack bench b1_z1_load`: RTI step time of the load-carrying MPC in its closed loop.

Runs the lockstep closed loop of scenario b1_z1_load (plant 1 kHz, MPC 70 Hz, WBC 400 Hz,
configs/scenarios/b1_z1_load.toml) for `--duration` seconds with the chosen controller's
error model and prints the median and p99 of one RTI step (preparation + feedback, ms,
the first step excluded), the OCP's size, and the machine.
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default 5)")
    parser.add_argument("--controller", default="ground_truth", choices=["nominal", "ground_truth"],
                        help="error model in the OCP (default ground_truth: the trig features)")
    parser.add_argument("--task", default="load_sin_w2")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario config value")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from robot_stack.machine import machine_line
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1.controllers import nominal_model
    from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
    from robot_stack.scenarios.b1_z1_load import load_object as lo

    if not args.duration > 0.1:
        raise SystemExit("--duration must be > 0.1 s")
    settings = scenario("b1_z1_load").settings(args.set)
    model, k0 = (nominal_model(lo.INPUT_NAMES, lo.OUTPUT_NAMES) if args.controller == "nominal"
                 else lo.ground_truth_model(args.task, settings.model.load_mass_kg))
    log = ManipulationLoop(settings, lo.LoadObject, args.task, Controller(args.controller, model, k0, False)).run(
        args.duration)
    ms = log.rti_ms[1:]
    out = {"benchmark": "b1_z1_load", "nx": lo.NX, "nu": lo.NU, "N": settings.ocp.N, "T_s": settings.ocp.T_s,
           "slack_inputs": len(lo.SLACK_INPUTS), "joint_limits": settings.bounds.joint_limits,
           "controller": args.controller, "task": args.task, "steps": int(ms.size),
           "rti_median_ms": float(np.median(ms)), "rti_p99_ms": float(np.percentile(ms, 99)),
           "rti_max_ms": float(ms.max()), "budget_ms": 1000.0 / settings.closed_loop.mpc_rate_hz,
           "machine": machine_line()}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"b1_z1_load RTI (nx {out['nx']}, nu {out['nu']} + {out['slack_inputs']} slacks, N {out['N']}, "
              f"T {out['T_s']} s, "
              f"{args.controller}, {args.task}, {out['steps']} steps in the closed loop)")
        print(f"  step median {out['rti_median_ms']:.2f} ms, p99 {out['rti_p99_ms']:.2f} ms, "
              f"max {out['rti_max_ms']:.2f} ms (budget {out['budget_ms']:.1f} ms)")
        print(f"  {out['machine']}")
    return 0
