"""The paper's experiment protocols as data: each a sweep of runs (controller x task x seed),
each run one record, resumable, with its table written by `robot-stack experiment NAME`.

    protocol.py    ExperimentOptions, RunKey, the interface of an experiment module
    records.py     the records file (append, resume), statistics over seeds, markdown, the report
    executor.py    who runs the runs (sequential here)
    command.py     the `robot-stack experiment` verb
    <one module per experiment, registered below>
"""

from __future__ import annotations

import importlib
from types import ModuleType

# experiment name -> module (each has NAME, a docstring, DEFAULT_SEEDS, DEFAULT_DURATION_S,
# runs, run_one, table and optionally figures: protocol.py)
EXPERIMENTS: dict[str, str] = {
    "load-table2": "robot_stack.experiments.load_table2",
    "load-table3": "robot_stack.experiments.load_table3",
    "load-table3-ablation": "robot_stack.experiments.load_table3_ablation",
    "load-training-seeds": "robot_stack.experiments.load_training_seeds",
    "door-friction-human": "robot_stack.experiments.door_friction_human",
    "door-spring": "robot_stack.experiments.door_spring",
    "door-stop-selection": "robot_stack.experiments.door_stop_selection",
    "door-stop": "robot_stack.experiments.door_stop",
    "ballbot-table4": "robot_stack.experiments.ballbot_table4",
    "ballbot-sigma-q": "robot_stack.experiments.ballbot_sigma_q",
}


def experiment(name: str) -> ModuleType:
    """The experiment module `name`; ValueError naming the known experiments otherwise."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; known experiments: {', '.join(EXPERIMENTS)}")
    return importlib.import_module(EXPERIMENTS[name])
