"""Table III's ablation on b1_z1_load (sin + exp disturbance): every multi-task and network variant, selected two ways.

The paper reports, per method, the best regret over an ablation: multi-task with the first
{3, 5, 7} training tasks x {6, 9} features; the neural network with {5, 10, 15} tasks x two
hidden layers of {20, 50, 100} x L = {9, 20} linear features. Each variant (controller names
`multitask9_t3`, `nn20_t15_w100`, ... of robot_stack/scenarios/b1_z1_load/sin_exp.py) runs on
the test task and on `SELECTION_TASKS` of the training tasks (the first and third of
training_ab, inside every variant's training set), the ground-truth MPC beside each for the
regret J(controller) - J(ground_truth). The table gives every variant's median regret on
both, then per method two selections: the variant with the lowest median regret on the test
task (the paper's choice) and the one with the lowest on the training tasks (a choice that
never sees the test task), with its regret on the test task.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from robot_stack.experiments import load_table3
from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen, with_reference

NAME = "load-table3-ablation"
SCENARIO = load_table3.SCENARIO
DEFAULT_SEEDS = 10
DEFAULT_DURATION_S = None
REFERENCE = load_table3.REFERENCE
MULTITASK = tuple(f"multitask{f}_t{t}" for f, t in itertools.product((6, 9), (3, 5, 7)))
NETWORKS = tuple(f"nn{n}_t{t}_w{w}" for n, t, w in itertools.product((9, 20), (5, 10, 15), (20, 50, 100)))
CONTROLLERS = MULTITASK + NETWORKS
SELECTION_TASKS = (0, 2)          # indices into [sin_exp] training_ab
FIGURES = load_table3.FIGURES


def tasks(options: ExperimentOptions) -> dict[str, tuple[tuple[float, float], str]]:
    """Task name -> ((a, b), 'test' | 'training'): the test tasks, then the selection tasks."""
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1_load import sin_exp

    settings = scenario(SCENARIO).settings(options.overrides)
    out = {sin_exp.task_name(ab): (ab, "test") for ab in sin_exp.pairs(settings, "test_ab")}
    training = sin_exp.pairs(settings, "training_ab")
    for i in SELECTION_TASKS:
        out[sin_exp.task_name(training[i])] = (training[i], "training")
    return out


def runs(options: ExperimentOptions) -> list[RunKey]:
    """task x seed x (ground truth, then every variant); the task's (a, b) and its role in the key."""
    all_tasks = tasks(options)
    names = chosen(options.tasks, list(all_tasks), "task")
    controllers = with_reference(REFERENCE, options.controllers, CONTROLLERS)
    return [RunKey(NAME, c, t, s, {"a": all_tasks[t][0][0], "b": all_tasks[t][0][1], "role": all_tasks[t][1]})
            for t in names for s in options.seed_range for c in controllers]


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run, as load-table3's."""
    return load_table3.run_one(key, options)


def _median_regret(records: Sequence[dict], role: str, controller: str) -> float:
    """Median over seeds and the tasks of `role` of the controller's regret."""
    values = []
    for t in rec.ordered((r["task"] for r in records if r.get("role") == role), []):
        values += list(rec.regrets(records, t, controller, REFERENCE))
    return rec.median(values)


def table(records: Sequence[dict]) -> str:
    """Every variant's median regret on the test and the training tasks, then the two selections per method."""
    caption = rec.sweep_caption(records, "Closed-loop cost regret vs ground truth, Table III's ablation")
    controllers = [c for c in rec.ordered((r["controller"] for r in records), CONTROLLERS) if c != REFERENCE]
    test = {c: _median_regret(records, "test", c) for c in controllers}
    train = {c: _median_regret(records, "training", c) for c in controllers}
    rows = [[c, rec.fmt(test[c]), rec.fmt(train[c])] for c in controllers]
    parts = [caption, rec.markdown_table(["controller", "median regret, test task", "median regret, training tasks"],
                                         rows)]
    picks = []
    for method, family in (("multi-task", MULTITASK), ("neural network", NETWORKS)):
        members = [c for c in controllers if c in family]
        if not members:
            continue
        by_test = min(members, key=lambda c: (rec.finite([test[c]]).size == 0, test[c]))
        by_train = min(members, key=lambda c: (rec.finite([train[c]]).size == 0, train[c]))
        picks.append([method, by_test, rec.fmt(test[by_test]), by_train, rec.fmt(test[by_train])])
    if picks:
        parts.append(rec.markdown_table(["method", "best on the test task (paper)", "its regret",
                                         "best on the training tasks", "its regret on the test task"], picks))
    return "\n\n".join(parts)
