"""Robot scenarios: a plant task set, controllers and the experiment protocol of one robot job.

Each scenario package exports `SCENARIO`, an object of the protocol in protocol.py (config,
controllers, collect, run); `scenario(name)` loads it. The B1 + Z1 load and door are objects
on one manipulation core (b1_z1/); the ballbot is its own.

    robot-stack run SCENARIO --controller NAME ...
    robot-stack collect SCENARIO
"""

from __future__ import annotations

import importlib

from robot_stack.scenarios.protocol import CollectOptions, RunOptions, RunResult, Scenario

# scenario name -> package (each exports SCENARIO)
SCENARIOS: dict[str, str] = {
    "b1_z1_load": "robot_stack.scenarios.b1_z1_load",
    "b1_z1_door": "robot_stack.scenarios.b1_z1_door",
    "ballbot": "robot_stack.scenarios.ballbot",
}

__all__ = ["SCENARIOS", "CollectOptions", "RunOptions", "RunResult", "Scenario", "scenario"]


def scenario(name: str) -> Scenario:
    """The registered scenario `name`; ValueError naming the known ones otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known scenarios: {', '.join(sorted(SCENARIOS))}")
    return importlib.import_module(SCENARIOS[name]).SCENARIO
