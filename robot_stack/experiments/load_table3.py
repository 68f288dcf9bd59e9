"""Paper Table III on b1_z1_load (sin + exp disturbance): regret J(controller) - J(ground_truth), median and quartiles.

Tasks: f = a sin(-2 pi wbar z0) + b exp([z0, z0dot] . k) (configs/tasks/load_sin_exp.toml), the
training and test (a, b) in the scenario config's [sin_exp] table
(robot_stack/scenarios/b1_z1_load/sin_exp.py). For each test task and each noise seed the
ground-truth MPC, the nominal MPC, multi-task with 6 and 9 features (trained on the first
`multitask_tasks` tasks) and the neural network with 9 and 20 features (on the first `nn_tasks`)
run in lockstep; per controller the median and the 25 % / 75 % quantiles over the seeds of
J(controller) - J(ground_truth) (paper Eq. 11 summed over the run). Training data (nominal MPC)
and models are made on first use and cached under out/tasks|models/b1_z1_load_sin_exp/.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen, with_reference

NAME = "load-table3"
SCENARIO = "b1_z1_load"
DEFAULT_SEEDS = 10
DEFAULT_DURATION_S = None          # the scenario config's duration_s (6 s)
CONTROLLERS = ("nominal", "multitask6", "multitask9", "nn9", "nn20")   # sin_exp.CONTROLLERS but the reference
REFERENCE = "ground_truth"
FIGURES = ("closed_loop_cost", "tracking_rmse", "fell", "mpc_failures", "wbc_fallback_ticks")


def test_tasks(options: ExperimentOptions) -> dict[str, tuple[float, float]]:
    """Task name -> (a, b) of the config's test_ab."""
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1_load import sin_exp

    settings = scenario(SCENARIO).settings(options.overrides)
    return {sin_exp.task_name(ab): ab for ab in sin_exp.pairs(settings, "test_ab")}


def runs(options: ExperimentOptions) -> list[RunKey]:
    """test task x seed x (ground truth, then the compared controllers); the task's (a, b) in the key."""
    tests = test_tasks(options)
    tasks = chosen(options.tasks, list(tests), "task")
    controllers = with_reference(REFERENCE, options.controllers, CONTROLLERS)
    return [RunKey(NAME, c, t, s, {"a": tests[t][0], "b": tests[t][1]})
            for t in tasks for s in options.seed_range for c in controllers]


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run of the sin + exp task (a, b); its cost and failure figures."""
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1_load import sin_exp

    t0 = time.perf_counter()
    sc = scenario(SCENARIO)
    settings = sc.settings(options.overrides)      # the scenario's typed settings (sin_exp reads them)
    duration = options.duration_s or settings.duration_s
    ab = (float(key.extra["a"]), float(key.extra["b"]))
    controller = sin_exp.make_controller(key.controller, settings, ab, Path.cwd(), _quiet)
    s = sc.summarise(settings, sin_exp.run(settings, controller, ab, duration, seed=key.seed))
    return rec.new_record(key, {"duration_s": duration, "model_key": controller.error_model.info.get("training_key"),
                                **{k: s[k] for k in FIGURES}}, time.perf_counter() - t0)


def _quiet(line: str) -> None:
    """No progress lines from training (the sweep prints its own)."""


def table(records: Sequence[dict]) -> str:
    """The caption line, then per test task a table: controller, median, 75 % and 25 % quantile of the regret."""
    tasks = rec.ordered((r["task"] for r in records), [])
    controllers = [c for c in rec.ordered((r["controller"] for r in records), CONTROLLERS) if c != REFERENCE]
    caption = rec.sweep_caption(records, "Closed-loop cost regret vs ground truth")
    parts = [caption]
    for t in tasks:
        rows = []
        for c in controllers:
            r = rec.regrets(records, t, c, REFERENCE)
            rows.append([c, rec.fmt(rec.median(r)), rec.fmt(rec.quantile(r, 0.75)), rec.fmt(rec.quantile(r, 0.25))])
        parts.append(f"{t}\n\n" + rec.markdown_table(["controller", "median", "75 % quantile", "25 % quantile"], rows))
    return "\n\n".join(parts)
