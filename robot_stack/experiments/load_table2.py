"""Paper Table II on b1_z1_load: median closed-loop cost regret J(controller) - J(ground_truth) per task.

For each task (Task 1: load_constant, 2: load_sin_w2, 3: load_sin_w6, 4 (unseen in training):
load_sin_w4) and each noise seed (the plant's sensor-noise realisation) every controller and the
ground-truth MPC run in lockstep; a cell is the median over the seeds of J(controller) -
J(ground_truth) of the same task and seed (paper Eq. 11 summed over the run; lower is better).
As in the paper's table, single-task (m) is the single-task MPC trained on Task m: it runs on
Task m and on the unseen Task 4 only. Learned models are trained once per training seed
(the config's [training] seed) on first use and cached under out/models/b1_z1_load/.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen, with_reference

NAME = "load-table2"
SCENARIO = "b1_z1_load"
DEFAULT_SEEDS = 10
DEFAULT_DURATION_S = None          # the scenario config's duration_s (6 s)
# the paper's task numbers -> plant tasks
TASKS = {"1": "load_constant", "2": "load_sin_w2", "3": "load_sin_w6", "4": "load_sin_w4"}
TRAINING = {"1": "load_constant", "2": "load_sin_w2", "3": "load_sin_w6"}   # single-task (m) of Task m
SINGLETASK = tuple(f"singletask@{t}" for t in TRAINING.values())
CONTROLLERS = ("nominal", *SINGLETASK, "offset", "multitask", "nn")
LABELS = {f"singletask@{t}": f"single-task ({m})" for m, t in TRAINING.items()}
UNSEEN = ("load_sin_w4",)
REFERENCE = "ground_truth"
FIGURES = ("closed_loop_cost", "tracking_rmse", "fell", "mpc_failures", "wbc_fallback_ticks", "k_final", "model_key")


def runs(options: ExperimentOptions) -> list[RunKey]:
    """task x seed x (ground truth, then the compared controllers; single-task (m) on Task m and
    the unseen task only)."""
    from robot_stack.scenarios import scenario

    scenario(SCENARIO).config(options.overrides)   # a bad --set fails here, before any run
    tasks = chosen(options.tasks, list(TASKS.values()), "task")
    controllers = with_reference(REFERENCE, options.controllers, CONTROLLERS)
    def runs_on(c: str, t: str) -> bool:
        return not c.startswith("singletask@") or t in UNSEEN or c == f"singletask@{t}"

    return [RunKey(NAME, c, t, s) for t in tasks for s in options.seed_range for c in controllers if runs_on(c, t)]


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run; its cost, tracking and failure figures."""
    from robot_stack.scenarios import RunOptions, scenario

    t0 = time.perf_counter()
    sc = scenario(SCENARIO)
    duration = options.duration_s or sc.config(options.overrides).positive("duration_s")
    s = sc.run(RunOptions(controller=key.controller, task=key.task, seed=key.seed, duration_s=duration,
                          overrides=list(options.overrides), quiet=True, save_plots=False)).summary
    return rec.new_record(key, {"duration_s": duration, **{k: s[k] for k in FIGURES}}, time.perf_counter() - t0)


def table(records: Sequence[dict]) -> str:
    """The caption line, then one row per controller, one column per task: median regret."""
    numbers = {name: number for number, name in TASKS.items()}
    tasks = rec.ordered((r["task"] for r in records), list(TASKS.values()))
    controllers = [c for c in rec.ordered((r["controller"] for r in records), CONTROLLERS) if c != REFERENCE]
    caption = rec.sweep_caption(records, "Median closed-loop cost regret vs ground truth")
    rows = [[LABELS.get(c, c)] + [rec.fmt(rec.median(rec.regrets(records, t, c, REFERENCE))) for t in tasks]
            for c in controllers]
    header = ["controller"] + [f"Task {numbers[t]}" if t in numbers else t for t in tasks]
    return caption + "\n\n" + rec.markdown_table(header, rows)
