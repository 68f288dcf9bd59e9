"""Paper door protocol (Sec. IV-C, Figs. 5 and 6) on b1_z1_door: door-angle tracking RMSE per friction level and a human run.

Training (on first use, cached under out/models/b1_z1_door/): the scenario config's
training_tasks, the 1.6 kg and 5.35 kg boxes and one human-disturbance run, collected under the
nominal MPC. Test: six friction levels (0, 1.6, 2.5, 4.0, 5.35, 7.11 kg; 0, 2.5, 4.0 and 7.11 kg
unseen: paper Tasks 1, 3, 4, 6) and one human-disturbance run, each with every noise seed (the
seed also draws the human pushes). A cell is the door-angle tracking error alpha_des - alpha,
RMSE over the run in deg, median [min, max] over the seeds; the controller's seed count in
brackets. Below the table: per task, how often multi-task beats nominal. Figures: the tracking
error over time per friction task (mean over the seeds; multi-task left, nominal right) and the
human run of the first seed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen

NAME = "door-friction-human"
SCENARIO = "b1_z1_door"
DEFAULT_SEEDS = 10
DEFAULT_DURATION_S = 5.0           # the ramp to 25.8 deg (2.75 s) and its hold
FRICTION_TASKS = (("Task 1 (0 kg, unseen)", "door_free"), ("Task 2 (1.6 kg)", "door_friction_1p6kg"),
                  ("Task 3 (2.5 kg, unseen)", "door_friction_2p5kg"), ("Task 4 (4.0 kg, unseen)", "door_friction_4kg"),
                  ("Task 5 (5.35 kg)", "door_friction_5p35kg"), ("Task 6 (7.11 kg, unseen)", "door_friction_7p11kg"))
HUMAN_TASK = ("Human disturbance", "door_human")
TEST_TASKS = FRICTION_TASKS + (HUMAN_TASK,)
CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask", "nn")
DEFAULT_CONTROLLERS = ("nominal", "multitask", "offset")
LABELS = {"nominal": "nominal", "ground_truth": "ground truth", "offset": "offset (B3)",
          "singletask": "single-task (B4, human run)", "multitask": "multi-task", "nn": "neural network"}
FIGURES = ("model_key", "tracking_rmse", "tracking_rmse_deg", "final_error", "final_angle_deg", "closed_loop_cost", "fell",
           "ee_force_max", "base_height_error_max", "mpc_failures", "wbc_fallback_ticks")
TRACE_STRIDE = 2                   # every second MPC tick of the error trace is kept


def runs(options: ExperimentOptions) -> list[RunKey]:
    """controller x task x seed (the old protocol's order: one controller's runs together)."""
    from robot_stack.scenarios import scenario

    scenario(SCENARIO).config(options.overrides)
    controllers = chosen(options.controllers, CONTROLLERS, "controller", DEFAULT_CONTROLLERS)
    tasks = chosen(options.tasks, [t for _, t in TEST_TASKS], "task")
    return [RunKey(NAME, c, t, s) for c in controllers for t in tasks for s in options.seed_range]


def trace_path(out: Path, key_id: str) -> Path:
    """Where a run's tracking-error trace is kept (npz: t [s], error_deg)."""
    return Path(out) / "traces" / f"{key_id}.npz"


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run; its tracking and failure figures; its error trace to traces/<id>.npz."""
    from robot_stack.scenarios import RunOptions, scenario

    t0 = time.perf_counter()
    result = scenario(SCENARIO).run(RunOptions(controller=key.controller, task=key.task, seed=key.seed,
                                               duration_s=options.duration_s, overrides=list(options.overrides),
                                               quiet=True, save_plots=False))
    log = result.log
    path = trace_path(options.out, key.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    error_deg = np.degrees(log.object_ref[:, 0] - log.object_q_true[:, 0])
    np.savez_compressed(path, t=log.t_s[::TRACE_STRIDE], error_deg=error_deg[::TRACE_STRIDE])
    return rec.new_record(key, {k: result.summary[k] for k in FIGURES}, time.perf_counter() - t0)


def table(records: Sequence[dict]) -> str:
    """Median [min, max] tracking RMSE (deg) per controller and task, then the verdict lines."""
    tasks = [(label, t) for label, t in TEST_TASKS if rec.where(records, task=t)]
    controllers = rec.ordered((r["controller"] for r in records), DEFAULT_CONTROLLERS + CONTROLLERS)
    rows = []
    for c in controllers:
        n_seeds = len({r["seed"] for r in rec.where(records, controller=c)})
        cells = [rec.median_range(r["tracking_rmse_deg"] for r in rec.where(records, controller=c, task=t))
                 for _, t in tasks]
        rows.append([f"{LABELS.get(c, c)} ({n_seeds})", *cells])
    text = rec.markdown_table(["controller (seeds)", *(label for label, _ in tasks)], rows)
    return text + "\n\n" + "\n".join(f"- {line}" for line in verdict(records))


def verdict(records: Sequence[dict]) -> list[str]:
    """Per test task: the multi-task median RMSE against the nominal one, and in how many seeds it is
    lower; then the runs that fell."""
    lines = []
    for label, task in TEST_TASKS:
        nominal = {r["seed"]: r["tracking_rmse"] for r in rec.where(records, controller="nominal", task=task)}
        pairs = [(r["tracking_rmse"], nominal[r["seed"]])
                 for r in rec.where(records, controller="multitask", task=task) if r["seed"] in nominal]
        if not pairs:
            continue
        m, n = np.array(pairs).T
        lines.append(f"{label}: multi-task median {np.degrees(np.median(m)):.2f} deg vs nominal "
                     f"{np.degrees(np.median(n)):.2f} deg; lower in {int(np.sum(m < n))}/{len(pairs)} seeds")
    fell = [r["id"] for r in records if r["fell"]]
    lines.append(f"runs that fell: {len(fell)} of {len(records)}" + (f" ({', '.join(fell)})" if fell else ""))
    return lines


def _mean_trace(out: Path, records: Sequence[dict], controller: str, task: str,
                seed: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, mean error_deg) over the kept traces of (controller, task[, seed]), cut to the shortest."""
    traces = []
    for r in rec.where(records, controller=controller, task=task):
        path = trace_path(out, r["id"])
        if (seed is None or r["seed"] == seed) and path.is_file():
            with np.load(path) as f:
                traces.append((f["t"], f["error_deg"]))
    if not traces:
        return None
    n = min(len(t) for t, _ in traces)
    return traces[0][0][:n], np.mean([e[:n] for _, e in traces], axis=0)


def figures(records: Sequence[dict], options: ExperimentOptions) -> list[Path]:
    """fig5 (friction tasks, mean over seeds, multi-task | nominal) and fig6 (human run, first seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(options.out)
    os.makedirs(out, exist_ok=True)
    files = []
    seeds = sorted({r["seed"] for r in records})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, c in zip(axes, ("multitask", "nominal")):
        for label, task in FRICTION_TASKS:
            trace = _mean_trace(out, records, c, task)
            if trace is not None:
                ax.plot(*trace, label=label)
        ax.set_title(f"{LABELS[c]} MPC")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("door angle tracking error [deg]")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Door pulling with added friction (mean over {len(seeds)} seeds)")
    files.append(out / "fig5_friction_tracking_error.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    if seeds:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for c, style in (("multitask", "-"), ("nominal", "--")):
            trace = _mean_trace(out, records, c, HUMAN_TASK[1], seed=seeds[0])  # one run: the pushes differ per seed
            if trace is not None:
                ax.plot(*trace, style, label=f"{LABELS[c]} MPC")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("tracking error [deg]")
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(f"Human disturbance (seed {seeds[0]}: the same pushes for both)")
        files.append(out / "fig6_human_tracking_error.png")
        fig.tight_layout()
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)
    return files
