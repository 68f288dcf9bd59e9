"""Robot scenarios: a plant task set, controllers and the experiment protocol of one robot job.

A scenario module (registered in SCENARIOS) provides

    CONTROLLERS: tuple[str, ...]                 # e.g. ("nominal", "ground_truth", "offset", ...)
    DEFAULT_TASK: str
    run(options: RunOptions) -> dict             # one closed-loop run; the summary (JSON-able)
    collect(options: CollectOptions) -> list[str]  # task-data files written (training data)

and is driven by `robot-stack run SCENARIO ...` and `robot-stack collect SCENARIO ...`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from types import ModuleType

# scenario name -> module
SCENARIOS: dict[str, str] = {
    "b1_z1_load": "robot_stack.scenarios.b1_z1_load",
    "ballbot": "robot_stack.scenarios.ballbot",
    "b1_z1_door": "robot_stack.scenarios.b1_z1_door",
}


@dataclass
class RunOptions:
    """What `robot-stack run` asks of a scenario."""

    controller: str
    mode: str = "lockstep"            # lockstep | realtime
    duration_s: float | None = None   # None: the scenario config's
    seed: int = 0
    task: str | None = None           # None: the scenario's default task
    overrides: list[str] = field(default_factory=list)  # --set KEY=VALUE
    record: str | None = None         # .rrd path
    plots: str | None = None          # folder for PNG plots (None: the scenario's default)
    quiet: bool = False               # no progress lines (for --json)


@dataclass
class CollectOptions:
    """What `robot-stack collect` asks of a scenario."""

    out_dir: str | None = None        # None: out/tasks/<scenario>
    tasks: list[str] | None = None    # None: the scenario's training tasks
    seed: int = 0
    overrides: list[str] = field(default_factory=list)
    quiet: bool = False


def scenario_module(name: str) -> ModuleType:
    """The module of a registered scenario; ValueError naming the known ones otherwise."""
    if name not in SCENARIOS:
        known = ", ".join(sorted(SCENARIOS)) or "none yet"
        raise ValueError(f"unknown scenario {name!r}; known scenarios: {known}")
    return importlib.import_module(SCENARIOS[name])
