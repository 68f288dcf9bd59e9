"""`robot-stack run b1_z1_load --mode realtime` (and `--mode lockstep --record PATH`): the
node set of configs/launch/b1_z1_load.toml, judged from its recording.

Real time: one process per node on the wall clock (`runtime.launcher.launch`), as the
ballbot's run does. Lockstep with `--record`: the same nodes in this process on simulated
time (`runtime.lockstep`), recorded. Either way the summary is built from the recording:
the MPC node's scalars (load state, reference, f_ee, K, y, e(z; K), RTI time, one row per
MPC tick) and the plant's (true base height, disturbance) go through the same `summarise`
as the single-process loop; real time adds the inspect report's rates, compute
percentiles, deadline misses, pids and the budget verdict (budgets in the launch config).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.scenarios.b1_z1_load.closed_loop import LoopResult

LAUNCH_PATH = repo_configs_dir() / "launch" / "b1_z1_load.toml"
CONTROLLER_NODES = ("estimator", "mpc", "wbc")


def launch_overrides(cfg: Config, controller: str, task: str, seed: int, overrides: list[str]) -> list[str]:
    """Launch-config assignments for one run: controller and task to the controller nodes,
    the task and noise seed to the plant, the state source to the estimator, the scenario
    `--set` overrides to every controller node."""
    sets = [f"launch.seed={seed}", f"nodes.plant.params.task={task}", f"nodes.plant.params.seed={seed}",
            f"nodes.estimator.params.state_source={cfg.table('closed_loop').string('state_source')}"]
    for node in CONTROLLER_NODES:
        sets += [f"nodes.{node}.params.controller={controller}", f"nodes.{node}.params.task={task}"]
    if overrides:
        listed = "[" + ", ".join(json.dumps(o) for o in overrides) + "]"
        sets += [f"nodes.{node}.params.overrides={listed}" for node in CONTROLLER_NODES]
    return sets


def _series(data, node: str, name: str, clock: str = "sim_time") -> tuple[np.ndarray, np.ndarray]:
    entity = data.scalars.get(f"/nodes/{node}/scalars/{name}")
    if entity is None:
        raise ValueError(f"the recording has no scalar {name!r} of node {node!r}")
    t = entity.get(clock, np.arange(entity["value"].size, dtype=float))
    order = np.argsort(t, kind="stable")
    return t[order], entity["value"][order]


def result_from_recording(data) -> LoopResult:
    """The run's LoopResult from a recording's MPC / plant / WBC scalars (per MPC tick, at the
    stamp of the state the plan started from)."""
    col = {name.rsplit("/", 1)[1]: None for name in data.scalars if name.startswith("/nodes/mpc/scalars/")}
    for name in col:
        col[name] = _series(data, "mpc", name)[1]
    ok = np.isfinite(col["rti_ms"])       # rows before the first plan hold NaN
    col = {k: v[ok] for k, v in col.items()}
    t = col["state_t"]                    # the stamp of the state each plan started from
    vec = lambda p: np.stack([col[f"{p}{a}"] for a in "xyz"], axis=1)  # noqa: E731
    n_k = sum(1 for k in col if k.startswith("k_"))
    t_plant, base_z = _series(data, "plant", "base_z")
    _, dist = _series(data, "plant", "disturbance")
    fallbacks = _series(data, "wbc", "fallback_ticks")[1]
    return LoopResult(
        t=t, load_pos=vec("load_"), load_vel=vec("load_v"), load_ref=vec("ref_"), f_ee=vec("f_ee_"),
        base_height=base_z, base_height0=float(base_z[0]),
        k=np.stack([col[f"k_{i}"] for i in range(n_k)], axis=1), y=col["error_y"],
        z=np.stack([col[k] for k in sorted(c for c in col if c.startswith("error_z"))], axis=1),
        e_pred=col["e_pred"], rti_ms=col["rti_ms"],
        statuses=["ok" if s > 0.5 else "failed" for s in col["plan_ok"]],
        wbc_fallbacks=int(np.nanmax(fallbacks)) if fallbacks.size else 0,
        true_disturbance=np.interp(t, t_plant, dist), base_plan_height=col["base_plan_z"])


def run_process_set(cfg: Config, options, task: str, duration_s: float, say, launch_path: Path = LAUNCH_PATH,
                    to_result=None, plant_gets_overrides: bool = False) -> tuple[dict, object]:
    """Run the node set of `launch_path` in options.mode ("realtime" | "lockstep"); (summary
    fields, the loop's result from the recording by `to_result`, default `result_from_recording`).
    `plant_gets_overrides`: the scenario --set overrides go to the plant node too (its params
    read the scenario config)."""
    from robot_stack.runtime.inspect_recording import format_report, inspect_recording, read_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.launcher import launch

    sets = launch_overrides(cfg, options.controller, task, options.seed, list(options.overrides))
    if plant_gets_overrides and options.overrides:
        sets.append("nodes.plant.params.overrides=[" + ", ".join(json.dumps(o) for o in options.overrides) + "]")
    spec = load_launch_config(launch_path, sets)
    record = options.record or str(Path(tempfile.mkdtemp(prefix=f"{spec.name}_rt_")) / "run.rrd")
    say(f"{spec.name}: {options.mode} process set {launch_path.name}, {duration_s:.1f} s, recording {record}")
    result = launch(spec, options.mode, duration_s, record, announce=say)
    report = inspect_recording(record)
    say(format_report(report))
    data = read_recording(record)
    loop = (to_result or result_from_recording)(data)
    nodes = {n["name"]: n for n in report["nodes"]}
    solve = data.scalars.get("/nodes/wbc/scalars/solve_ms", {}).get("value", np.zeros(0))
    fields = {
        "mode": options.mode, "exit_code": result.exit_code, "recording": record,
        "budgets_met": bool(report["budgets_met"]) and result.exit_code == 0,
        "pids": {k: v["pid"] for k, v in nodes.items()},
        "rate_hz": {k: v["rate_hz"] for k, v in nodes.items()},
        "compute_ms_p50": {k: v["compute_ms"]["p50"] for k, v in nodes.items()},
        "compute_ms_p99": {k: v["compute_ms"]["p99"] for k, v in nodes.items()},
        "deadline_miss_fraction": {k: v["deadline_miss_fraction"] for k, v in nodes.items()},
        "missed_checks": [f"{k}: {c['check']} ({c['value']:.4g} vs {c['limit']:.4g})"
                          for k, v in nodes.items() for c in v["checks"] if not c["ok"]],
        "wbc_solve_ms_p99": float(np.nanpercentile(solve, 99)) if solve.size else float("nan"),
    }
    return fields, loop
