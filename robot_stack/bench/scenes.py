"""`robot-stack bench scenes`: the cost of one mj_step per scene, and of one plant step.

For each scene: start from the `home` keyframe and time `--steps` calls of `mj_step`
one by one (perf_counter_ns), resetting to home every `--reset-every` steps so the
state stays representative (B1 + Z1 standing on four feet under the standing joint PD,
computed outside the timed region; the ballbot with its ball in contact). Then the same
for `Plant.step` advancing one physics substep (mj_step1/mj_step2 + disturbances + sensor
readings + noise), the cost the runtime pays per plant tick. Prints median, p99 and mean
in microseconds, the configuration and the machine.
"""

from __future__ import annotations

from robot_stack.bench.timing_stats import duration_stats

import argparse
import json
import time

import numpy as np

SCENE_TASKS = {"b1_z1": "b1_z1_stand", "b1_z1_load": "load_sin_exp", "b1_z1_door": "door_human",
               "ballbot": "ballbot_perturbed"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per scene (default 3000)")
    parser.add_argument("--reset-every", type=int, default=300, help="reset to home every N steps (default 300)")
    parser.add_argument("--scenes", nargs="*", default=list(SCENE_TASKS), choices=list(SCENE_TASKS))
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")




def _pd_hold(plant):
    """A function (sensors -> tau) holding the home posture (B1 + Z1), or zero torque."""
    if plant.scene == "ballbot":
        return lambda s: np.zeros(len(plant.input_names))
    from sim_bridge.standing_pd import standing_pd

    return standing_pd(plant)


def bench_scene(scene: str, steps: int, reset_every: int) -> dict[str, object]:
    import mujoco

    from sim_bridge.plant import Plant

    plant = Plant(SCENE_TASKS[scene])
    m, d = plant.model, plant.data
    control = _pd_hold(plant)
    key = m.key("home").id
    # raw mj_step
    mujoco.mj_resetDataKeyframe(m, d, key)
    raw = np.empty(steps, dtype=np.int64)
    q_adr, v_adr, act = plant._joint_qadr, plant._joint_dadr, plant._actuator_ids
    for k in range(steps):
        if k % reset_every == 0:
            mujoco.mj_resetDataKeyframe(m, d, key)
        tau = control({"joint_q": d.qpos[q_adr], "joint_v": d.qvel[v_adr]})
        d.ctrl[act] = tau if scene != "ballbot" else 0.0
        t0 = time.perf_counter_ns()
        mujoco.mj_step(m, d)
        raw[k] = time.perf_counter_ns() - t0
    # the plant node, one substep per call
    node = np.empty(steps, dtype=np.int64)
    contacts = []
    plant.reset()
    out = plant.step(0.0)
    t = 0.0
    for k in range(steps):
        if k % reset_every == 0:
            plant.reset()
            t = 0.0
            out = plant.step(t)
        tau = control(out["sensors"])
        t += plant.dt
        t0 = time.perf_counter_ns()
        out = plant.step(t, {"tau": tau})
        node[k] = time.perf_counter_ns() - t0
        contacts.append(d.ncon)
    return {"scene": scene, "task": SCENE_TASKS[scene], "nq": int(m.nq), "nv": int(m.nv), "nu": int(m.nu),
            "timestep_s": float(m.opt.timestep), "mean_contacts": float(np.mean(contacts)),
            "mj_step": duration_stats(raw), "plant_step": duration_stats(node)}


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_info, machine_line

    if args.steps < 10 or args.reset_every < 1:
        raise SystemExit("--steps must be >= 10 and --reset-every >= 1")
    results = [bench_scene(s, args.steps, args.reset_every) for s in args.scenes]
    config = {"steps": args.steps, "reset_every": args.reset_every}
    if args.json:
        print(json.dumps({"benchmark": "scenes", "config": config, "machine": machine_info(), "results": results}))
        return 0
    print(f"bench scenes: {args.steps} steps per scene, reset to home every {args.reset_every}")
    print(machine_line())
    print(f"{'scene':<12} {'nv':>3} {'contacts':>8} | {'mj_step median':>14} {'p99':>8} | {'Plant.step median':>17} {'p99':>8}  [us]")
    for r in results:
        a, b = r["mj_step"], r["plant_step"]
        print(f"{r['scene']:<12} {r['nv']:>3} {r['mean_contacts']:>8.1f} | {a['median_us']:>14.1f} {a['p99_us']:>8.1f} | "
              f"{b['median_us']:>17.1f} {b['p99_us']:>8.1f}")
    return 0
