"""Scenario b1_z1_door (issue 6, paper Sec. IV-C): B1 + Z1 standing, pulling a door open.

    robot-stack run b1_z1_door --controller multitask --task door_friction_2p5kg --json
    robot-stack collect b1_z1_door           # training data under the nominal MPC

The MPC (mpc_model.py) is b1_z1_load's single rigid body plus the door (alpha, alpha_dot)
with the handle as the end-effector contact; the closed loop (closed_loop.py) runs the
plant at 1 kHz, the RTI at 70 Hz and the whole-body QP at 400 Hz in lockstep;
controllers.py gives each controller's error model on alpha_ddot.
Numbers: configs/scenarios/b1_z1_door.toml.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robot_stack.scenarios import CollectOptions, RunOptions
from robot_stack.scenarios.b1_z1_load import loop_statistics
from robot_stack.scenarios.b1_z1_door.controllers import CONTROLLERS, check_controller

DEFAULT_TASK = "door_friction_2p5kg"
MODES = ("lockstep", "realtime")

__all__ = ["CONTROLLERS", "DEFAULT_TASK", "collect", "collect_tasks", "run", "summarise"]


def _say(quiet: bool):
    return (lambda s: None) if quiet else (lambda s: print(s, flush=True))


def summarise(cfg, result) -> dict:
    """Door-angle tracking and cost numbers of one LoopResult (angles in rad unless _deg)."""
    c = cfg.table("cost")
    q_a, q_ad = c.positive("q_alpha"), c.positive("q_alpha_dot")
    r_ee = np.array(c.vector("r_ee", length=3))
    dt = 1.0 / cfg.table("closed_loop").positive("mpc_rate_hz")
    e = result.alpha_des - result.alpha_true
    e_dot = result.alpha_dot_des - result.alpha_dot
    tracking_cost = float(dt * 0.5 * np.sum(q_a * e ** 2 + q_ad * e_dot ** 2))
    cost = tracking_cost + float(dt * 0.5 * np.sum(result.f_ee ** 2 * r_ee))
    dz_base = np.abs(result.base_height - result.base_height0)
    tol = cfg.table("closed_loop").positive("fall_height_tolerance_m")
    return {
        "tracking_rmse": float(np.sqrt(np.mean(e ** 2))),       # rad, alpha_des - alpha (true)
        "tracking_rmse_deg": float(np.degrees(np.sqrt(np.mean(e ** 2)))),
        "final_error": float(abs(e[-1])),                        # rad
        "final_angle_rad": float(result.alpha_true[-1]),
        "final_angle_deg": float(np.degrees(result.alpha_true[-1])),
        "max_angle_deg": float(np.degrees(result.alpha_true.max())),
        "desired_final_angle_deg": float(np.degrees(result.alpha_des[-1])),
        "closed_loop_cost": cost,          # paper Eq. 11 (l_o) summed over the MPC ticks (times dt)
        "tracking_cost": tracking_cost,
        "fell": bool(result.fell or dz_base.max() > tol),
        "base_height_error_max": float(dz_base.max()),
        # (NaN from a recording: the node set does not log the true grasp error)
        "grasp_error_max": float(np.max(result.grasp_error)) if np.isfinite(result.grasp_error).any() else None,
        "ee_force_max": float(np.linalg.norm(result.f_ee, axis=1).max()),
        **loop_statistics(result),
    }


def save_plots(result, folder: str, title: str) -> list[str]:
    """PNGs: door angle vs reference, K over time, measured vs predicted error."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result.t, np.degrees(result.alpha_true), label="door angle")
    ax.plot(result.t, np.degrees(result.alpha_des), "--", label="desired")
    ax.set_xlabel("t [s]"), ax.set_ylabel("alpha [deg]"), ax.set_title(title), ax.legend()
    files.append(os.path.join(folder, "door_angle.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result.t, result.k)
    ax.set_xlabel("t [s]"), ax.set_ylabel("K"), ax.set_title(f"{title}: error-model coefficients")
    files.append(os.path.join(folder, "k.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result.t, result.y, ".", ms=2, label="measured y = alpha_ddot_hat - f_n")
    ax.plot(result.t, result.e_pred, label="model e(z; K)")
    ax.set_xlabel("t [s]"), ax.set_ylabel("[rad/s^2]"), ax.set_title(f"{title}: error"), ax.legend()
    files.append(os.path.join(folder, "error.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    return files


def collect_tasks(cfg, tasks: list[str], out_dir: Path, seed: int, say) -> list[str]:
    """Run `tasks` under the nominal MPC on the [collect] reference; write <out_dir>/<task>.npz each."""
    from robot_stack.learning import TaskData
    from sim_bridge.tasks import load_task
    from robot_stack.scenarios.b1_z1_door.closed_loop import reference_points, run_loop
    from robot_stack.scenarios.b1_z1_door.controllers import INPUT_NAMES, OUTPUT_NAMES, nominal_model

    os.makedirs(out_dir, exist_ok=True)
    c = cfg.table("collect")
    duration = c.positive("duration_s")
    points = reference_points(cfg, "collect")
    files = []
    for name in tasks:
        say(f"collect: {name} under the nominal MPC")
        model, k0 = nominal_model()
        r = run_loop(cfg, name, model, k0, False, duration, seed=seed, progress=say, reference=points)
        keep = r.t >= cfg.table("closed_loop").number("settle_s", min=0.0)
        data = TaskData(z=r.z[keep], y=r.y[keep], name=name, t=r.t[keep], input_names=INPUT_NAMES,
                        output_names=OUTPUT_NAMES,
                        meta={"scenario": "b1_z1_door", "controller": "nominal", "seed": seed,
                              "task_fingerprint": load_task(name).fingerprint()})
        path = out_dir / f"{name}.npz"
        data.save(path)
        files.append(str(path))
        say(f"collect: wrote {path} ({data.n_samples} samples)")
    return files


def collect(options: CollectOptions) -> list[str]:
    """Run the training tasks under the nominal controller; write one TaskData file each."""
    from robot_stack.scenarios.b1_z1_door.closed_loop import scenario_config

    cfg = scenario_config(options.overrides)
    out_dir = Path(options.out_dir) if options.out_dir else Path.cwd() / cfg.string("tasks_dir")
    tasks = options.tasks or [str(n) for n in cfg.get("training_tasks", type=list)]
    return collect_tasks(cfg, tasks, out_dir, options.seed, _say(options.quiet))


def run_with_result(options: RunOptions):
    """One closed-loop run: (summary dict, LoopResult) — the experiment tool needs the traces."""
    check_controller(options.controller)
    if options.mode not in MODES:
        raise ValueError(f"b1_z1_door runs in mode {', '.join(MODES)} only (got {options.mode!r})")
    from robot_stack.scenarios.b1_z1_door.closed_loop import run_loop, scenario_config
    from robot_stack.scenarios.b1_z1_door.controllers import controller_model

    cfg = scenario_config(options.overrides)
    say = _say(options.quiet)
    task = options.task or cfg.string("default_task", DEFAULT_TASK)
    root = Path.cwd()
    duration = options.duration_s if options.duration_s is not None else cfg.positive("duration_s")
    tasks_dir = root / cfg.string("tasks_dir")
    model, k0, adapt = controller_model(
        options.controller, cfg, task, root, lambda names: collect_tasks(cfg, names, tasks_dir, 0, say), say)
    say(f"b1_z1_door: controller {options.controller}, task {task}, {duration:.1f} s, mode {options.mode}")
    extra = {}
    if options.mode == "realtime" or options.record:
        # the node set of configs/launch/b1_z1_door.toml (process_set.py), judged from its recording
        from robot_stack.scenarios.b1_z1_door.process_set import run_process_set

        extra, result = run_process_set(cfg, options, task, duration, say)
    else:
        result = run_loop(cfg, task, model, k0, adapt, duration, seed=options.seed, progress=say)
    summary = {"scenario": "b1_z1_door", "controller": options.controller, "task": task, "seed": options.seed,
               "mode": options.mode, **summarise(cfg, result), **extra}
    return summary, result


def run(options: RunOptions) -> dict:
    """One closed-loop run; the summary of `summarise` plus controller, task and plot files."""
    summary, result = run_with_result(options)
    from robot_stack.scenarios.b1_z1_door.closed_loop import scenario_config

    cfg = scenario_config(options.overrides)
    suffix = "" if "budgets_met" not in summary else f"_{options.mode}_nodes"   # the node set's runs beside the loop's
    folder = options.plots or os.path.join(cfg.string("plots_dir"), f"{options.controller}_{summary['task']}{suffix}")
    summary["plots"] = save_plots(result, folder, f"{options.controller} on {summary['task']}")
    return summary
