"""Arrival latency of an input: arrival time minus the source's wall stamp, on the tick that first uses it."""

import math

import numpy as np
import pytest

from robot_stack.config import repo_configs_dir
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.lockstep import build_runners
from robot_stack.runtime.messages import encode


def test_arrival_column_holds_arrival_minus_source_wall_stamp_on_first_use_only():
    spec = load_launch_config(repo_configs_dir() / "launch" / "demo.toml")
    plant = next(r for r in build_runners(spec) if r.spec.name == "plant")
    force_schema = type(plant.node).INPUTS["force"]
    col = plant.telemetry.index["in/cartpole/force/arrival_ms"]
    assert "in/cartpole/measurement/arrival_ms" not in plant.telemetry.index  # only where configured

    wall_stamp, arrival = 100.000250, 100.001125  # source measured at 100.00025 s, here 0.875 ms later
    payload = encode(force_schema, 0, 0.0, wall_stamp, {"force": np.array([1.0])})
    assert plant.offer("force", payload, arrival)
    plant.tick(0.001, 0.001, 100.002)
    plant.record(0.001, 0.001, 1e-4, 1e-3, 0.0, False)
    plant.tick(0.002, 0.002, 100.003)  # same message again: not fresh, no arrival sample
    plant.record(0.002, 0.002, 1e-4, 1e-3, 0.0, False)
    rows = plant.take_batch().rows
    assert rows[0, col] == pytest.approx(0.875, abs=1e-9)
    assert math.isnan(rows[1, col])


def test_demo_plant_records_the_arrival_of_its_commands_with_a_budget():
    spec = load_launch_config(repo_configs_dir() / "launch" / "demo.toml")
    assert spec.node("plant").arrival_latency_p99_ms == {"cartpole/force": 1.5}
    assert spec.node("plant").inputs["force"].record_arrival
    assert not spec.node("controller").inputs["estimate"].record_arrival
    # (the lockstep inspect test in test_lockstep.py passes with this budget in the config: lockstep
    # runs have no wall-clock arrival, and inspect skips that check there)
