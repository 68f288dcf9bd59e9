"""Door stop on b1_z1_door: the cautious MPC's chance level and the baseline's constant variance, chosen on the training tasks.

The multi-task cautious MPC (the door-stop row backed off by beta * std, beta = Phi^-1(level))
with the door stop in the scene (as in `door-stop`) on the scenario's training tasks only (the
1.6 kg and 5.35 kg boxes and the human run, 5 s), for each candidate level of LEVELS. Rule: the
level with the fewest stop-violation ticks summed over these runs, ties broken by the smallest sum
over the tasks of the median tracking RMSE. The nominal cautious baseline then gets the same
level and, as its constant Var(e), the median over the chosen level's runs of each run's median
error variance phi(z)' P phi(z) of the adapter (after 1 s: the prior before sigma_r is known is
left out): the same back-off on a constant variance. These are the [mpc.cautious] defaults.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from robot_stack.experiments import records as rec
from robot_stack.experiments.door_stop import STOP, VARIANCE_FROM_S, run_once, tables
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen
from robot_stack.mpc.uncertainty_propagation import beta_from_chance

NAME = "door-stop-selection"
SCENARIO = "b1_z1_door"
DEFAULT_SEEDS = 2
DEFAULT_DURATION_S = 5.0
LEVELS = (0.8, 0.9, 0.95, 0.99)
CONTROLLERS = ("multitask_cautious",)
TASKS = (("Task 2 (1.6 kg, training)", "door_friction_1p6kg"), ("Task 5 (5.35 kg, training)", "door_friction_5p35kg"),
         ("Human disturbance (training)", "door_human"))


def runs(options: ExperimentOptions) -> list[RunKey]:
    """level x task x seed (the training tasks of the scenario config)."""
    from robot_stack.scenarios import scenario

    settings = scenario(SCENARIO).settings(STOP + list(options.overrides))
    training = [t for _, t in TASKS]
    if sorted(training) != sorted(settings.training_tasks):
        raise ValueError(f"{NAME} runs on the training tasks {training}; the config's are {list(settings.training_tasks)}")
    controllers = chosen(options.controllers, CONTROLLERS, "controller")
    tasks = chosen(options.tasks, training, "task")
    return [RunKey(NAME, c, t, s, {"level": lv}) for c in controllers for lv in LEVELS for t in tasks
            for s in options.seed_range]


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    t0 = time.perf_counter()
    overrides = STOP + [f"mpc.cautious.level={key.extra['level']!r}"] + list(options.overrides)
    figures = run_once(key, options, overrides, options.duration_s, None)
    return rec.new_record(key, figures, time.perf_counter() - t0)


def choice(records: Sequence[dict]) -> dict:
    """{"level", "constant_variance", "per_level": [(level, violation ticks, summed median RMSE)]}
    by the rule of the module docstring."""
    per_level = []
    for lv in sorted({r["level"] for r in records}):
        mine = rec.where(records, level=lv)
        ticks = sum(int(r["door_stop_violations"]) for r in mine)
        rmse = sum(rec.median(r["tracking_rmse_deg"] for r in rec.where(mine, task=t)) for t in {r["task"] for r in mine})
        per_level.append((lv, ticks, rmse))
    if not per_level:
        return {"level": None, "constant_variance": None, "per_level": []}
    best = min(per_level, key=lambda x: (x[1], x[2]))[0]
    var = rec.median(r.get("error_var_median") for r in rec.where(records, level=best))
    return {"level": best, "constant_variance": var, "per_level": per_level}


def table(records: Sequence[dict]) -> str:
    labels = {lv: f"level {lv}" for lv in LEVELS}
    text = tables(records, TASKS, LEVELS, labels, row_of=lambda r: r["level"])
    c = choice(records)
    lines = [f"- level {lv}: {ticks} violation ticks, summed median RMSE {rmse:.3f} deg"
             for lv, ticks, rmse in c["per_level"]]
    if c["level"] is not None:
        lines.append(f"- chosen: level {c['level']} (beta {beta_from_chance(c['level']):.3f}); "
                     f"constant variance {c['constant_variance']:.4g} (rad/s^2)^2 (median over its runs of the "
                     f"adapter's phi' P phi after {VARIANCE_FROM_S:g} s)")
    return text + "\n" + "\n".join(lines)

