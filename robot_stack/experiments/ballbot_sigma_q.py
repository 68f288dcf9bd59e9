"""The Kalman sigma_q of each learned ballbot controller, chosen on TRAINING trajectories only.

For each training trajectory (default move_y and arm_fold; the test trajectory is refused) and
seed: one ground-truth run, then every (model, sigma_q) pair of SIGMA_Q (the model's
`learning.sigma_q_per_model.<model>` set to it); each run's joint-position RMSE against the
ground-truth run (lockstep, noisy sensors). Below the table: per model the sigma_q with the
lowest mean joint RMSE over the trajectories and seeds, the value for
`[learning.sigma_q_per_model]`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from robot_stack.experiments import ballbot_reference as ref
from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, with_reference

NAME = "ballbot-sigma-q"
SCENARIO = "ballbot"
# a run that finds its seed's ground-truth joint trajectory missing writes it (ballbot_reference.py):
# two workers could write one file at once, so its runs go one by one
PARALLEL_SAFE = False
DEFAULT_SEEDS = 1
DEFAULT_DURATION_S = None          # the config's [closed_loop] duration_s
REFERENCE = "ground_truth"
CONTROLLERS = ("offset", "singletask", "multitask")
DEFAULT_TRAJECTORIES = ("move_y", "arm_fold")
SIGMA_Q = (1e-6, 1e-5, 1e-4)       # random-walk variances per MPC tick


def overrides(options: ExperimentOptions, trajectory: str, sigma_q: float | None = None,
              model: str | None = None) -> list[str]:
    """Noisy sensors on `trajectory`, the sweep's --set overrides, then the model's sigma_q."""
    sets = ["closed_loop.state_source=sensors", f"closed_loop.trajectory={trajectory}", *options.overrides]
    if sigma_q is not None:
        sets.append(f"learning.sigma_q_per_model.{model}={sigma_q:g}")
    return sets


def runs(options: ExperimentOptions) -> list[RunKey]:
    """trajectory x seed x (ground truth, then model x sigma_q); ValueError for a non-training trajectory."""
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.ballbot.trajectories import trajectory_names

    training, test = trajectory_names(scenario(SCENARIO).settings(options.overrides).trajectories)
    asked = list(options.tasks) if options.tasks is not None else list(DEFAULT_TRAJECTORIES)
    bad = [t for t in asked if t not in training]
    if bad:
        raise ValueError(f"not training trajectories: {bad} (training: {', '.join(training)}; "
                         f"{test!r} is the test trajectory and is not used here)")
    models = with_reference(REFERENCE, options.controllers, CONTROLLERS)[1:]
    keys = []
    for t in asked:
        for s in options.seed_range:
            keys.append(RunKey(NAME, REFERENCE, t, s))
            keys += [RunKey(NAME, m, t, s, {"sigma_q": q}) for m in models for q in SIGMA_Q]
    return keys


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run on a training trajectory; its joint RMSE vs ground truth and final EE error."""
    from robot_stack.scenarios import RunOptions, scenario

    t0 = time.perf_counter()
    sc = scenario(SCENARIO)
    sigma_q = key.extra.get("sigma_q")
    sets = overrides(options, key.task, sigma_q, key.controller)
    duration = ref.run_duration_s(sc.config(sets), options.duration_s)
    result = sc.run(RunOptions(controller=key.controller, seed=key.seed, duration_s=duration, overrides=sets,
                               quiet=True, save_plots=False))
    if key.controller == REFERENCE:
        ref.save_reference(options.out, key.task, key.seed, result.log)
        rmse = 0.0
    else:
        q_gt = ref.reference_q(options.out, key.task, key.seed, duration, overrides(options, key.task))
        rmse = ref.joint_rmse(ref.joint_positions(result.log), q_gt)
    s = result.summary
    figures = {"duration_s": duration, "joint_rmse_vs_ground_truth": rmse, "final_ee_error": s["final_ee_error"],
               "fell": s["fell"], "max_tilt_deg": s["max_tilt_deg"]}
    return rec.new_record(key, figures, time.perf_counter() - t0)


def best_sigma_q(records: Sequence[dict]) -> dict[str, tuple[float, float]]:
    """Per model: (sigma_q, mean joint RMSE) of the sigma_q with the lowest mean joint RMSE."""
    best = {}
    for m in rec.ordered((r["controller"] for r in records if r["controller"] != REFERENCE), CONTROLLERS):
        means = {}
        for q in sorted({r["sigma_q"] for r in rec.where(records, controller=m)}):
            v = rec.finite(r["joint_rmse_vs_ground_truth"] for r in rec.where(records, controller=m, sigma_q=q))
            if v.size:
                means[q] = float(v.mean())
        if means:
            q = min(means, key=means.get)
            best[m] = (q, means[q])
    return best


def table(records: Sequence[dict]) -> str:
    """One row per (trajectory, model, sigma_q): joint RMSE and final EE error (medians over seeds,
    FELL if any run fell); then the best sigma_q per model."""
    rows = []
    for t in rec.ordered((r["task"] for r in records), DEFAULT_TRAJECTORIES):
        for m in rec.ordered((r["controller"] for r in records if r["controller"] != REFERENCE), CONTROLLERS):
            for q in sorted({r["sigma_q"] for r in rec.where(records, task=t, controller=m)}):
                rs = rec.where(records, task=t, controller=m, sigma_q=q)
                rows.append([t, m, f"{q:.0e}", rec.fmt(rec.median(r["joint_rmse_vs_ground_truth"] for r in rs)),
                             rec.fmt(rec.median(r["final_ee_error"] for r in rs)),
                             "FELL" if any(r["fell"] for r in rs) else ""])
    seeds = len({r["seed"] for r in records})
    text = rec.markdown_table(["trajectory", "model", "sigma_q", "joint RMSE", "final EE [m]", "fell"], rows)
    best = best_sigma_q(records)
    lines = [f"- {m}: sigma_q = {q:g} (mean joint RMSE {v:.4f})" for m, (q, v) in best.items()]
    return (f"Joint RMSE vs the ground-truth MPC on training trajectories ({seeds} seeds)\n\n" + text
            + "\n\nLowest mean joint RMSE per model:\n\n" + "\n".join(lines))
