"""`robot-stack bench ballbot`: the ballbot MPC's RTI step (preparation + feedback) in its lockstep loop.

Runs the scenario's closed loop (lockstep, ground-truth state) for --duration simulated
seconds with each chosen controller and prints the RTI step's median and p99 [ms], the
OCP's sizes and the machine. Timing only: the loop's closed-loop numbers are printed
for orientation, not judged here.
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controllers", nargs="+", default=["nominal"],
                        help="nominal, ground_truth, offset, singletask, multitask (learned ones train on demand)")
    parser.add_argument("--duration", type=float, default=4.0, metavar="S")
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from robot_stack.machine import machine_line
    from robot_stack.models.ballbot_description import BallbotParameters
    from robot_stack.scenarios.ballbot.closed_loop import run_lockstep
    from robot_stack.scenarios.ballbot.collection import ee_function
    from robot_stack.scenarios.ballbot.controllers import make_controller
    from robot_stack.scenarios.ballbot.scenario import OUT_DIR, SCENARIO
    from robot_stack.scenarios.ballbot.trajectories import load_trajectory
    from sim_bridge.plant import Plant

    settings = SCENARIO.settings()
    task = settings.default_task
    trajectory = load_trajectory(settings.trajectories, settings.trajectories.test)
    radius = BallbotParameters.from_config().ball_radius
    rows = []
    for name in args.controllers:
        controller, nominal = make_controller(settings, name, task, OUT_DIR)
        ocp = controller.solver.ocp
        logs = run_lockstep(settings, controller, Plant(task), trajectory, args.duration, nominal, radius,
                            ee_function(nominal))
        rti = np.asarray(logs["rti_ms"][1:])
        rows.append({"controller": name, "N": ocp.N, "T_s": ocp.T, "nx": ocp.nx, "nu": ocp.nu,
                     "n_parameters": ocp.n_parameters, "steps": int(rti.size),
                     "rti_median_ms": float(np.median(rti)), "rti_p99_ms": float(np.percentile(rti, 99)),
                     "rti_max_ms": float(rti.max()), "fell": bool(logs["fell"])})
    if args.json:
        print(json.dumps({"machine": machine_line(), "results": rows}, indent=1))
        return 0
    print(f"ballbot RTI step (HPIPM, codegen), lockstep {args.duration:g} s; {machine_line()}")
    for r in rows:
        print(f"  {r['controller']:<13} N={r['N']} T={r['T_s']} s nx={r['nx']} nu={r['nu']} np={r['n_parameters']}: "
              f"median {r['rti_median_ms']:.2f} ms, p99 {r['rti_p99_ms']:.2f} ms, max {r['rti_max_ms']:.2f} ms "
              f"({r['steps']} steps)")
    return 0
