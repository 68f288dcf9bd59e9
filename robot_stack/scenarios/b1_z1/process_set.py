"""`robot-stack run <b1_z1 scenario> --mode realtime` (and `--mode lockstep --record PATH`): the
node set of configs/launch/<scenario>.toml, judged from its recording.

Real time: one process per node on the wall clock (`runtime.launcher.launch`). Lockstep with
`--record`: the same nodes in this process on simulated time, recorded. Either way the run's
LoopLog is read back from the recording: the MPC node's scalars (one row per MPC tick, at the
stamp of the state the plan started from) and the plant's (true base height and object state,
disturbance); real time adds the inspect report's rates, compute percentiles, deadline misses,
pids and the budget verdict (budgets in the launch config).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

CONTROLLER_NODES = ("estimator", "mpc", "wbc")


def launch_overrides(scenario: str, state_source: str, controller: str, task: str, seed: int,
                     overrides: list[str]) -> list[str]:
    """Launch-config assignments for one run: the scenario, controller and task to the nodes,
    the task and noise seed to the plant, the state source to the estimator, the scenario
    `--set` overrides to the plant and every controller node."""
    sets = [f"launch.seed={seed}", f"nodes.plant.params.task={task}", f"nodes.plant.params.seed={seed}",
            f"nodes.plant.params.scenario={scenario}",
            f"nodes.estimator.params.state_source={state_source}"]
    for node in CONTROLLER_NODES:
        sets += [f"nodes.{node}.params.scenario={scenario}", f"nodes.{node}.params.controller={controller}",
                 f"nodes.{node}.params.task={task}"]
    if overrides:
        listed = "[" + ", ".join(json.dumps(o) for o in overrides) + "]"
        sets += [f"nodes.{node}.params.overrides={listed}" for node in ("plant",) + CONTROLLER_NODES]
    return sets


def _series(data, node: str, name: str, clock: str = "sim_time") -> tuple[np.ndarray, np.ndarray]:
    entity = data.scalars.get(f"/nodes/{node}/scalars/{name}")
    if entity is None:
        raise ValueError(f"the recording has no scalar {name!r} of node {node!r}")
    t = entity.get(clock, np.arange(entity["value"].size, dtype=float))
    order = np.argsort(t, kind="stable")
    return t[order], entity["value"][order]


def log_from_recording(data):
    """The run's LoopLog from a recording's MPC / plant / WBC scalars (nodes.py names them)."""
    from robot_stack.scenarios.b1_z1.loop_log import LoopLog

    col = {name.rsplit("/", 1)[1]: None for name in data.scalars if name.startswith("/nodes/mpc/scalars/")}
    for name in col:
        col[name] = _series(data, "mpc", name)[1]
    ok = np.isfinite(col["rti_ms"])       # rows before the first plan hold NaN
    col = {k: v[ok] for k, v in col.items()}
    t = col["state_t"]

    def stack(prefix: str) -> np.ndarray:
        names = sorted((c for c in col if c.startswith(prefix) and c[len(prefix):].isdigit()),
                       key=lambda c: int(c[len(prefix):]))
        return np.stack([col[c] for c in names], axis=1) if names else np.zeros((t.size, 0))

    object_q = stack("object_q_")
    t_plant, base_z = _series(data, "plant", "base_z")
    true = np.stack([np.interp(t, t_plant, _series(data, "plant", f"object_{i}")[1])
                     for i in range(object_q.shape[1])], axis=1)
    _, dist = _series(data, "plant", "disturbance")
    fallbacks = _series(data, "wbc", "fallback_ticks")[1]
    xyz = lambda p: np.stack([col[f"{p}{a}"] for a in "xyz"], axis=1)  # noqa: E731
    return LoopLog(
        t_s=t, object_q=object_q, object_v=stack("object_v_"), object_q_true=true, object_ref=stack("object_ref_"),
        f_ee_plan_n=xyz("f_ee_plan_"), f_ee_applied_n=xyz("f_ee_applied_"),
        base_height_m=base_z, base_height0_m=float(base_z[0]), k=stack("k_"), y=col["error_y"], z=stack("error_z"),
        e_pred=col["e_pred"], rti_ms=col["rti_ms"], disturbance=np.interp(t, t_plant, dist),
        grasp_error_m=np.full(t.size, np.nan), base_plan_height_m=col["base_plan_z"],
        statuses=["ok" if s > 0.5 else "failed" for s in col["plan_ok"]],
        wbc_fallback_ticks=int(np.nanmax(fallbacks)) if fallbacks.size else 0)


def run_process_set(scenario, settings, options, task: str, duration_s: float, say) -> tuple[dict, object]:
    """Run the node set of the scenario's launch config in options.mode ("realtime" | "lockstep");
    (summary fields, the LoopLog read from the recording)."""
    from robot_stack.runtime.inspect_recording import format_report, inspect_recording, read_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.launcher import launch

    sets = launch_overrides(scenario.name, settings.closed_loop.state_source, options.controller, task, options.seed, list(options.overrides))
    spec = load_launch_config(scenario.launch_path, sets)
    record = options.record or str(Path(tempfile.mkdtemp(prefix=f"{spec.name}_rt_")) / "run.rrd")
    say(f"{spec.name}: {options.mode} process set {scenario.launch_path.name}, {duration_s:.1f} s, recording {record}")
    result = launch(spec, options.mode, duration_s, record, announce=say)
    data = read_recording(record)
    report = inspect_recording(record, data=data)
    say(format_report(report))
    log = log_from_recording(data)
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
    return fields, log

