"""`robot-stack bench estimation`: the cost of one estimator tick.

Sensor readings are recorded first from the `load_sin_w2` plant (B1 + Z1 with the 1 kg
load, held by a joint PD about home; outside the timed region). Then each is timed call
by call (perf_counter_ns) on those readings: `FloatingBaseEstimator.step` (IMU + leg
kinematics Kalman filter, configs/estimation/b1_z1_base.toml),
`ConstantAccelerationFilter.update` (the load's 3 channels, position and velocity,
configs/estimation/load_acceleration.toml) and `ErrorMeasurement.measure` (y = a_hat -
f_n with the PointMassLoad CasADi Function). Prints median, p99 and mean in microseconds,
the configuration and the machine.
"""

from __future__ import annotations

from robot_stack.bench.timing_stats import duration_stats

import argparse
import json
import time

import numpy as np

TASK = "load_sin_w2"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=2000, help="timed ticks per component (default 2000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")




def _record(steps: int) -> tuple[list[dict], float]:
    from sim_bridge.plant import Plant

    plant = Plant(TASK)
    from sim_bridge.standing_pd import standing_pd

    control = standing_pd(plant)
    out = plant.step(0.0)
    readings = []
    for k in range(1, steps + 1):
        s = out["sensors"]
        readings.append(s)
        out = plant.step(k * plant.dt, {"tau": control(s)})
    return readings, plant.dt


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_info, machine_line
    from robot_stack.config import Config, repo_configs_dir
    from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement, FloatingBaseEstimator
    from robot_stack.models import robot
    from robot_stack.models.object_models import PointMassLoad

    if args.steps < 10:
        raise SystemExit("--steps must be >= 10")
    readings, dt = _record(args.steps)
    cfg_dir = repo_configs_dir() / "estimation"
    model = robot("b1_z1")
    base = FloatingBaseEstimator.from_config(cfg_dir / "b1_z1_base.toml", model)
    load_cfg = Config.load(cfg_dir / "load_acceleration.toml")
    acc = ConstantAccelerationFilter.from_config(load_cfg.table("filter"))
    meas = ErrorMeasurement.from_config(load_cfg.table("error_measurement"),
                                        PointMassLoad(1.0, model.gravity.linear).function("dynamics"),
                                        locations=lambda x, u: x[2:3], output_rows=(5,))
    u = np.array([0.0, 0.0, 9.81])
    times = {name: np.empty(args.steps, dtype=np.int64) for name in ("base", "acceleration", "error")}
    for k, s in enumerate(readings):
        t = float(s["stamp"])
        t0 = time.perf_counter_ns()
        base.step(t, s)
        t1 = time.perf_counter_ns()
        est = acc.update(t, s["object_q"], s["object_v"])
        t2 = time.perf_counter_ns()
        meas.measure(t, est.acceleration[2:3], np.concatenate([est.position, est.velocity]), u)
        t3 = time.perf_counter_ns()
        times["base"][k], times["acceleration"][k], times["error"][k] = t1 - t0, t2 - t1, t3 - t2
    skip = min(10, args.steps // 10)  # first calls build caches
    results = {name: duration_stats(ns[skip:]) for name, ns in times.items()}
    config = {"steps": args.steps, "task": TASK, "rate_hz": 1.0 / dt, "feet": len(base.settings.feet),
              "contact_rule": base.settings.contact_rule}
    if args.json:
        print(json.dumps({"benchmark": "estimation", "config": config, "machine": machine_info(),
                          "results": results}))
        return 0
    print(f"bench estimation: {args.steps} ticks at {1.0 / dt:.0f} Hz of task {TASK} "
          f"(first {skip} not counted), contact rule {config['contact_rule']!r}")
    print(machine_line())
    labels = {"base": "FloatingBaseEstimator.step", "acceleration": "ConstantAccelerationFilter.update (3 ch)",
              "error": "ErrorMeasurement.measure (CasADi f_n)"}
    print(f"{'component':<42} {'median':>8} {'p99':>8} {'mean':>8}  [us]")
    for name, r in results.items():
        print(f"{labels[name]:<42} {r['median_us']:>8.1f} {r['p99_us']:>8.1f} {r['mean_us']:>8.1f}")
    return 0
