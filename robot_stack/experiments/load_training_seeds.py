"""The spread over training seeds of the load's multi-task rows (paper Tables II and III).

A learned model depends on its training run (the frequency search's restarts, the network's
initial weights): the paper trains once and reports one number per row. Here the multi-task
models of Table II (E = 3, the four tasks) and Table III (6 and 9 features, the sin + exp test
task) are trained with each training seed of TRAINING_SEEDS ([training] seed overridden per
run) and each is run on every noise seed. The ground-truth MPC (which learns nothing) runs once
per task and noise seed. A cell is, per training seed, the median regret over the noise seeds
(as in the tables); the table gives the median and the range of those medians over the training
seeds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from robot_stack.experiments import load_table2, load_table3
from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen

NAME = "load-training-seeds"
SCENARIO = "b1_z1_load"
DEFAULT_SEEDS = 10
DEFAULT_DURATION_S = None          # the scenario config's duration_s (6 s)
TRAINING_SEEDS = (0, 1, 2, 3, 4)
REFERENCE = "ground_truth"
TABLE2 = ("multitask",)            # load-table2's controllers whose spread is measured
TABLE3 = ("multitask6", "multitask9")
LABELS = {"multitask": "multi-task (E = 3), Table II", "multitask6": "multi-task (6), Table III",
          "multitask9": "multi-task (9), Table III"}


def runs(options: ExperimentOptions) -> list[RunKey]:
    """Per task and noise seed: the ground truth, then each controller with each training seed
    (key field training_seed)."""
    from robot_stack.scenarios import scenario

    scenario(SCENARIO).config(options.overrides)
    tests3 = load_table3.test_tasks(options)
    asked = chosen(options.tasks, list(load_table2.TASKS.values()) + list(tests3), "task")
    t2 = [t for t in load_table2.TASKS.values() if t in asked]
    t3 = {t: ab for t, ab in tests3.items() if t in asked}
    keys: list[RunKey] = []
    for t in t2:
        for s in options.seed_range:
            keys.append(RunKey(NAME, REFERENCE, t, s, {"table": 2}))
            keys += [RunKey(NAME, c, t, s, {"table": 2, "training_seed": k}) for c in TABLE2 for k in TRAINING_SEEDS]
    for t, (a, b) in t3.items():
        for s in options.seed_range:
            keys.append(RunKey(NAME, REFERENCE, t, s, {"table": 3, "a": a, "b": b}))
            keys += [RunKey(NAME, c, t, s, {"table": 3, "a": a, "b": b, "training_seed": k})
                     for c in TABLE3 for k in TRAINING_SEEDS]
    return keys


def model_of(key: RunKey) -> tuple:
    """The trained model a run uses (pilot runs train each one once before the parallel ones)."""
    return key.controller, key.extra.get("training_seed")


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """The run of load-table2 or load-table3 with [training] seed = the key's training seed."""
    seed = key.extra.get("training_seed")
    opts = options if seed is None else dataclasses.replace(
        options, overrides=tuple(options.overrides) + (f"training.seed={int(seed)}",))
    module = load_table2 if key.extra["table"] == 2 else load_table3
    return module.run_one(key, opts)


def table(records: Sequence[dict]) -> str:
    """Per controller and task: median [min, max] over training seeds of the median regret over
    noise seeds, and each training seed's median."""
    caption = rec.sweep_caption(records, "Median cost regret vs ground truth per training seed")
    rows = []
    tasks = rec.ordered((r["task"] for r in records), list(load_table2.TASKS.values()))
    for c in TABLE2 + TABLE3:
        for t in tasks:
            per_seed = []
            for k in TRAINING_SEEDS:
                mine = [r for r in records if r["controller"] == c and r["task"] == t and r.get("training_seed") == k]
                ref = {r["seed"]: r["closed_loop_cost"] for r in rec.where(records, task=t, controller=REFERENCE)}
                regrets = [r["closed_loop_cost"] - ref[r["seed"]] for r in mine if r["seed"] in ref]
                per_seed.append(rec.median(regrets) if regrets else float("nan"))
            if all(v != v for v in per_seed):   # no run of c on t
                continue
            falls = sum(bool(r.get("fell")) for r in records if r["controller"] == c and r["task"] == t)
            rows.append([LABELS.get(c, c), t, rec.median_range(per_seed, 4), " / ".join(rec.fmt(v) for v in per_seed),
                         str(falls)])
    header = ["controller", "task", "median [min, max] over training seeds",
              "per training seed " + ", ".join(map(str, TRAINING_SEEDS)), "runs that fell"]
    return caption + "\n\n" + rec.markdown_table(header, rows)
