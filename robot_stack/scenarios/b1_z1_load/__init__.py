"""Scenario b1_z1_load (issue 5, paper Sec. IV-A): B1 + Z1 carrying a 1 kg load under a disturbance.

    robot-stack run b1_z1_load --controller ground_truth --task load_sin_w2 --json
    robot-stack collect b1_z1_load           # training data under the nominal MPC

The MPC (mpc_model.py) is a single rigid body of the robot plus the load as a point mass;
the closed loop (closed_loop.py) runs the plant at 1 kHz, the RTI at 70 Hz and the
whole-body QP at 400 Hz in lockstep; controllers.py gives each controller's error model.
Numbers: configs/scenarios/b1_z1_load.toml.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from robot_stack.scenarios import CollectOptions, RunOptions
from robot_stack.scenarios.b1_z1_load.controllers import CONTROLLERS, check_controller

DEFAULT_TASK = "load_sin_w2"
MODES = ("lockstep", "realtime")

__all__ = ["CONTROLLERS", "DEFAULT_TASK", "collect", "collect_tasks", "run", "summarise"]


def _say(quiet: bool):
    return (lambda s: None) if quiet else (lambda s: print(s, flush=True))


def summarise(cfg, result) -> dict:
    """Tracking and cost numbers of one LoopResult (see run)."""
    c = cfg.table("cost")
    q_o = np.concatenate([c.vector("q_load_pos", length=3), c.vector("q_load_vel", length=3)])
    r_ee = np.array(c.vector("r_ee", length=3))
    dt = 1.0 / cfg.table("closed_loop").positive("mpc_rate_hz")
    e_pos = result.load_pos - result.load_ref
    e = np.hstack([e_pos, result.load_vel])
    tracking_cost = float(dt * 0.5 * np.sum(e * e * q_o))
    cost = tracking_cost + float(dt * 0.5 * np.sum(result.f_ee ** 2 * r_ee))
    dz_base = np.abs(result.base_height - result.base_height0)
    tol = cfg.table("closed_loop").positive("fall_height_tolerance_m")
    return {
        "tracking_rmse": float(np.sqrt(np.mean(np.sum(e_pos ** 2, axis=1)))),
        "tracking_rmse_z": float(np.sqrt(np.mean(e_pos[:, 2] ** 2))),
        "final_error": float(np.linalg.norm(e_pos[-1])),
        "closed_loop_cost": cost,          # paper Eq. 11 summed over the MPC ticks (times dt)
        "tracking_cost": tracking_cost,    # its load-state part only
        "fell": bool(dz_base.max() > tol),
        "base_height_error_max": float(dz_base.max()),
        **loop_statistics(result),
    }


def loop_statistics(result) -> dict:
    """Run length [s], MPC ticks and failures, WBC fallback ticks, RTI step median / p99 [ms]
    (first tick excluded) and the final K of a closed loop's result (load or door)."""
    ms = result.rti_ms[1:] if result.rti_ms.size > 1 else result.rti_ms
    return {
        "duration_s": float(result.t[-1]) if result.t.size else 0.0,
        "mpc_ticks": int(result.t.size),
        "mpc_failures": int(sum(s != "ok" for s in result.statuses)),
        "wbc_fallback_ticks": int(result.wbc_fallbacks),
        "rti_ms_median": float(np.median(ms)),
        "rti_ms_p99": float(np.percentile(ms, 99)),
        "k_final": result.k[-1].tolist(),
    }


def save_plots(result, folder: str, title: str) -> list[str]:
    """PNGs: load height vs reference, K over time, predicted vs measured error."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result.t, result.load_pos[:, 2], label="load height (measured)")
    ax.plot(result.t, result.load_ref[:, 2], "--", label="reference")
    ax.set_xlabel("t [s]"), ax.set_ylabel("z [m]"), ax.set_title(title), ax.legend()
    files.append(os.path.join(folder, "load_height.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result.t, result.k)
    ax.set_xlabel("t [s]"), ax.set_ylabel("K"), ax.set_title(f"{title}: error-model coefficients")
    files.append(os.path.join(folder, "k.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result.t, result.y, ".", ms=2, label="measured y = a_hat - f_n")
    ax.plot(result.t, result.e_pred, label="model e(z; K)")
    if result.true_disturbance is not None:
        ax.plot(result.t, result.true_disturbance, ":", label="true disturbance / m")
    ax.set_xlabel("t [s]"), ax.set_ylabel("[m/s^2]"), ax.set_title(f"{title}: error"), ax.legend()
    files.append(os.path.join(folder, "error.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    return files


def collect_tasks(cfg, tasks: list[str], out_dir: Path, seed: int, say) -> list[str]:
    """Run `tasks` under the nominal MPC on the [collect] sweep; write <out_dir>/<task>.npz each."""
    from robot_stack.learning import TaskData
    from sim_bridge.tasks import load_task
    from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop
    from robot_stack.scenarios.b1_z1_load.controllers import INPUT_NAMES, OUTPUT_NAMES, nominal_model

    os.makedirs(out_dir, exist_ok=True)
    c = cfg.table("collect")
    sweep = json.dumps(c.get("height_reference", type=list))
    duration = c.positive("duration_s")
    cfg = cfg.with_overrides([f"closed_loop.height_reference={sweep}"])
    files = []
    for name in tasks:
        say(f"collect: {name} under the nominal MPC")
        model, k0 = nominal_model()
        r = run_loop(cfg, name, model, k0, False, duration, seed=seed, progress=say)
        keep = r.t >= cfg.table("closed_loop").number("settle_s", min=0.0)
        data = TaskData(z=r.z[keep], y=r.y[keep], name=name, t=r.t[keep], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES,
                        meta={"scenario": "b1_z1_load", "controller": "nominal", "seed": seed,
                              "task_fingerprint": load_task(name).fingerprint()})
        path = out_dir / f"{name}.npz"
        data.save(path)
        files.append(str(path))
        say(f"collect: wrote {path} ({data.n_samples} samples)")
    return files


def collect(options: CollectOptions) -> list[str]:
    """Run the training tasks under the nominal controller; write one TaskData file each."""
    from robot_stack.scenarios.b1_z1_load.closed_loop import scenario_config

    cfg = scenario_config(options.overrides)
    out_dir = Path(options.out_dir) if options.out_dir else Path.cwd() / cfg.string("tasks_dir")
    tasks = options.tasks or [str(n) for n in cfg.get("training_tasks", type=list)]
    return collect_tasks(cfg, tasks, out_dir, options.seed, _say(options.quiet))


def run(options: RunOptions) -> dict:
    """One closed-loop run; the summary of `summarise` plus controller, task and plot files.

    lockstep: the single-process loop (closed_loop.run_loop); with `--record PATH` the node
    set of configs/launch/b1_z1_load.toml in lockstep instead, recorded. realtime: that node
    set as processes on the wall clock, with the inspect report's budget verdict
    (process_set.py)."""
    check_controller(options.controller)
    if options.mode not in MODES:
        raise ValueError(f"b1_z1_load runs in mode {', '.join(MODES)} only (got {options.mode!r})")
    from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop, scenario_config
    from robot_stack.scenarios.b1_z1_load.controllers import controller_model

    cfg = scenario_config(options.overrides)
    say = _say(options.quiet)
    task = options.task or cfg.string("default_task", DEFAULT_TASK)
    root = Path.cwd()
    duration = options.duration_s if options.duration_s is not None else cfg.positive("duration_s")
    tasks_dir = root / cfg.string("tasks_dir")
    # (a learned model is trained here, before any node process starts)
    model, k0, adapt = controller_model(
        options.controller, cfg, task, root, lambda names: collect_tasks(cfg, names, tasks_dir, 0, say), say)
    say(f"b1_z1_load: controller {options.controller}, task {task}, {duration:.1f} s, mode {options.mode}")
    extra = {}
    if options.mode == "realtime" or options.record:
        from robot_stack.scenarios.b1_z1_load.process_set import run_process_set

        extra, result = run_process_set(cfg, options, task, duration, say)
    else:
        result = run_loop(cfg, task, model, k0, adapt, duration, seed=options.seed, progress=say)
    summary = {"scenario": "b1_z1_load", "controller": options.controller, "task": task, "seed": options.seed,
               **summarise(cfg, result), **extra}
    suffix = "" if not extra else f"_{options.mode}_nodes"   # the node set's runs beside the loop's
    folder = options.plots or os.path.join(cfg.string("plots_dir"), f"{options.controller}_{task}{suffix}")
    summary["plots"] = save_plots(result, folder, f"{options.controller} on {task}")
    return summary
