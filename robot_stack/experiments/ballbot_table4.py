"""Paper Table IV and Fig. 4 on the ballbot: median final end-effector error and joint RMSE against the ground-truth MPC.

For each seed (one sensor-noise realisation of the perturbed plant) every controller runs the
unseen test trajectory in lockstep with the controller reading the noisy sensors
(closed_loop.state_source = sensors); the ground-truth MPC runs first, and every controller's
joint-position RMSE is taken against its run (ballbot_reference.py). The table has the median
final end-effector error beside the paper's Table IV, the median joint RMSE and the falls; the
figure is a boxplot of the joint RMSE. The run seed is also the learned models' training seed
(the scenario's rule): a new seed trains models of its own.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from robot_stack.experiments import ballbot_reference as ref
from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen, with_reference

NAME = "ballbot-table4"
SCENARIO = "ballbot"
# a run that finds its seed's ground-truth joint trajectory missing writes it (ballbot_reference.py):
# two workers could write one file at once, so its runs go one by one
PARALLEL_SAFE = False
DEFAULT_SEEDS = 10
DEFAULT_DURATION_S = None          # the config's [closed_loop] duration_s (8 s)
REFERENCE = "ground_truth"
CONTROLLERS = ("nominal", "offset", "singletask", "multitask")
ORDER = (REFERENCE, *CONTROLLERS)
BASE_OVERRIDES = ("closed_loop.state_source=sensors",)
#: paper Table IV, median final end-effector error [m] (no offset or single-task values there)
PAPER_FINAL_EE_M = {"ground_truth": 0.0167, "multitask": 0.0182, "nominal": 0.0765}
FIGURES = ("final_ee_error", "max_tilt_deg", "fell", "rti_ms_median", "rti_ms_p99")


def overrides(options: ExperimentOptions) -> list[str]:
    """Noisy sensors, then the sweep's --set overrides."""
    return [*BASE_OVERRIDES, *options.overrides]


def runs(options: ExperimentOptions) -> list[RunKey]:
    """seed x (ground truth, then the compared controllers) on the config's test trajectory."""
    from robot_stack.scenarios import scenario

    trajectory = ref.trajectory_of(scenario(SCENARIO).settings(overrides(options)))
    tasks = chosen(options.tasks, [trajectory], "task (trajectory)")
    controllers = with_reference(REFERENCE, options.controllers, CONTROLLERS)
    return [RunKey(NAME, c, t, s) for t in tasks for s in options.seed_range for c in controllers]


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run; its final end-effector error, joint RMSE vs ground truth, tilt, falls, RTI time."""
    from robot_stack.scenarios import RunOptions, scenario

    t0 = time.perf_counter()
    sc = scenario(SCENARIO)
    sets = overrides(options)
    duration = ref.run_duration_s(sc.config(sets), options.duration_s)
    result = sc.run(RunOptions(controller=key.controller, seed=key.seed, duration_s=duration, overrides=sets,
                               quiet=True, save_plots=False))
    q = ref.joint_positions(result.log)
    if key.controller == REFERENCE:
        ref.save_reference(options.out, key.task, key.seed, result.log)
        rmse = 0.0
    else:
        rmse = ref.joint_rmse(q, ref.reference_q(options.out, key.task, key.seed, duration, sets))
    figures = {"duration_s": duration, **{k: result.summary[k] for k in FIGURES}, "joint_rmse_vs_ground_truth": rmse}
    return rec.new_record(key, figures, time.perf_counter() - t0)


def table(records: Sequence[dict]) -> str:
    """Per controller: median final EE error [m], the paper's, median joint RMSE, falls (of runs)."""
    seeds = len({r["seed"] for r in records})
    rows = []
    for c in rec.ordered((r["controller"] for r in records), ORDER):
        rs = rec.where(records, controller=c)
        rows.append([c, rec.fmt(rec.median(r["final_ee_error"] for r in rs)), rec.fmt(PAPER_FINAL_EE_M.get(c)),
                     rec.fmt(rec.median(r["joint_rmse_vs_ground_truth"] for r in rs)),
                     f"{sum(bool(r['fell']) for r in rs)} of {len(rs)}"])
    caption = f"Ballbot, test trajectory, noisy sensors, {seeds} noise realisations"
    return caption + "\n\n" + rec.markdown_table(
        ["controller", "median final EE error [m]", "paper Table IV [m]", "median joint RMSE vs ground truth",
         "falls"], rows)


def figures(records: Sequence[dict], options: ExperimentOptions) -> list[Path]:
    """joint_rmse_boxplot.png: the joint RMSE vs ground truth over the seeds, per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [c for c in rec.ordered((r["controller"] for r in records), ORDER) if c != REFERENCE]
    if not others:
        return []
    seeds = len({r["seed"] for r in records})
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.boxplot([[r["joint_rmse_vs_ground_truth"] for r in rec.where(records, controller=c)] for c in others])
    ax.set_xticks(range(1, len(others) + 1), others)
    ax.set_ylabel("joint-position RMSE vs ground-truth MPC")
    ax.set_title(f"ballbot, test trajectory, {seeds} noise realisations")
    fig.tight_layout()
    path = Path(options.out) / "joint_rmse_boxplot.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
