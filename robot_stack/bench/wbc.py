"""`robot-stack bench wbc`: per-tick cost of the whole-body QP in a MuJoCo closed loop.

B1 + Z1 (task b1_z1_stand, ground-truth state) under WholeBodyController at 400 Hz for
`--ticks` ticks: the plan holds the base, swings the arm (joint2, joint3 sinusoids that
bring the gripper near the trunk, so the self-collision rows switch on and off) and a
lateral push hits the trunk every `--push-every` seconds. Timed per tick (perf_counter,
inside the controller, WbcTimings): "pinocchio" what is left to Pinocchio and coal (the
joint placements and the self-collision distance queries; ~0 without self-collision),
"build" the QP data (the one generated function: model terms, every row, H, g), "solve"
proxsuite and the solution check, and the whole `step` call. Run twice:
with and without the self-collision rows. Prints median and p99 in microseconds, cold
restarts and fallbacks, the configuration and the machine. The plant's own time is
not counted.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

WBC_RATE_HZ = 400.0
ARM_SWING_RAD = (0.0, 0.9, -0.6, 0.0, 0.0, 0.0)   # amplitude per arm joint
ARM_OFFSET_RAD = (0.0, 0.9, -0.6, 0.0, 0.0, 0.0)  # mean offset from home
ARM_SWING_HZ = 0.4
PUSH_FORCE_N = (0.0, 200.0, 0.0)
PUSH_DURATION_S = 0.2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ticks", type=int, default=3000, help="WBC ticks per configuration (default 3000)")
    parser.add_argument("--push-every", type=float, default=2.0, help="seconds between lateral pushes (default 2)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a value of configs/wbc/b1_z1.toml (repeatable)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _stats(seconds: np.ndarray) -> dict[str, float]:
    us = np.asarray(seconds) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "mean_us": float(us.mean()),
            "max_us": float(us.max())}


def bench_closed_loop(overrides: list[str], ticks: int, push_every: float) -> dict[str, object]:
    from robot_stack.config import Config
    from robot_stack.wbc import WholeBodyController
    from robot_stack.wbc.controller import default_config_path
    from sim_bridge.plant import Plant

    cfg = Config.load(default_config_path()).with_overrides(overrides)
    ctrl = WholeBodyController(cfg)
    plant = Plant("b1_z1_stand")
    trunk = plant.model.body("trunk").id
    out = plant.step(0.0)
    q0 = out["ground_truth"]["q_pin"].copy()
    arm = ctrl.arm_task.q_indices
    swing, offset = np.array(ARM_SWING_RAD), np.array(ARM_OFFSET_RAD)
    rows = {"pinocchio": [], "build": [], "solve": [], "step": []}
    active_rows, iters = [], []
    tau = np.zeros(len(plant.input_names))
    next_tick, done = 0.0, 0
    while done < ticks:
        t = plant.time
        if t >= next_tick - 1e-9:
            gt = out["ground_truth"]
            plan = ctrl.hold_plan(t, q0)
            plan.arm_q = q0[arm] + offset + swing * np.sin(2.0 * np.pi * ARM_SWING_HZ * t)
            plan.leg_q = None
            tau = ctrl.step(t, gt["q_pin"], gt["v_pin"], plan)
            s = ctrl.status
            rows["pinocchio"].append(s.timings.pinocchio)
            rows["build"].append(s.timings.build)
            rows["solve"].append(s.timings.solve)
            rows["step"].append(s.timings.total)
            iters.append(s.qp_iterations)
            if ctrl.self_collision is not None:
                active_rows.append(int(np.sum(ctrl.self_collision.active_pairs >= 0)))
            next_tick += 1.0 / WBC_RATE_HZ
            done += 1
        if push_every > 0 and (t % push_every) >= push_every - PUSH_DURATION_S:
            plant.data.xfrc_applied[trunk, 0:3] = PUSH_FORCE_N
        out = plant.step(t + plant.dt, {"tau": tau})
    fell = abs(float(out["ground_truth"]["q_pin"][2] - q0[2])) > 0.05
    return {"self_collision": ctrl.self_collision_enabled, "overrides": overrides,
            "n_x": ctrl.qp.n_x, "n_eq": ctrl.qp.n_eq, "n_in": ctrl.qp.n_in,
            "ticks": ticks, "qp_solves": ctrl.qp_solves, "cold_restarts": ctrl.cold_restarts,
            "fallbacks": dict(ctrl.fallback_counts), "fell": fell,
            "mean_qp_iterations": float(np.mean(iters)),
            "mean_active_collision_rows": float(np.mean(active_rows)) if active_rows else 0.0,
            **{name: _stats(np.array(v)) for name, v in rows.items()}}


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_info, machine_line

    if args.ticks < 10:
        raise SystemExit("--ticks must be >= 10")
    results = [bench_closed_loop(list(args.set), args.ticks, args.push_every),
               bench_closed_loop(list(args.set) + ["self_collision.enabled=false"], args.ticks, args.push_every)]
    config = {"ticks": args.ticks, "rate_hz": WBC_RATE_HZ, "push_every_s": args.push_every,
              "push_force_n": list(PUSH_FORCE_N), "arm_swing_rad": list(ARM_SWING_RAD),
              "arm_swing_hz": ARM_SWING_HZ, "config": "configs/wbc/b1_z1.toml", "overrides": list(args.set)}
    if args.json:
        print(json.dumps({"benchmark": "wbc", "config": config, "machine": machine_info(), "results": results}))
        return 0
    print(f"bench wbc: {args.ticks} ticks at {WBC_RATE_HZ:.0f} Hz per configuration, B1 + Z1 closed loop in MuJoCo "
          f"(arm swing, {PUSH_FORCE_N[1]:.0f} N push every {args.push_every} s); configs/wbc/b1_z1.toml {args.set}")
    print(machine_line())
    print(f"{'self-collision':<15} {'n_x/eq/in':>10} | {'pinocchio':>15} | {'build':>15} | {'solve':>15} | "
          f"{'step':>15} | {'iters':>5} {'rows':>4} {'cold':>4} {'fallback':>8}")
    print(f"{'':<15} {'':>10} | {'median    p99':>15} | {'median    p99':>15} | {'median    p99':>15} | "
          f"{'median    p99':>15} |   [us]")
    for r in results:
        cells = " | ".join(f"{r[k]['median_us']:>7.1f} {r[k]['p99_us']:>7.1f}" for k in ("pinocchio", "build", "solve", "step"))
        print(f"{'on' if r['self_collision'] else 'off':<15} {r['n_x']:>3}/{r['n_eq']:>2}/{r['n_in']:>2} | {cells} | "
              f"{r['mean_qp_iterations']:>5.1f} {r['mean_active_collision_rows']:>4.1f} {r['cold_restarts']:>4} "
              f"{sum(r['fallbacks'].values()):>8}" + ("  FELL" if r["fell"] else ""))
    return 0
