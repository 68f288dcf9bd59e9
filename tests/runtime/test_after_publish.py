"""A node's optional after_publish(t): run once per tick, after the tick's outputs are out."""

import sys

import numpy as np

from robot_stack.config import Config
from robot_stack.runtime.fault_nodes import COUNT
from robot_stack.runtime.lockstep import run_lockstep
from .launch_tables import spec_with_nodes

LOG: list[tuple] = []


class Source:
    INPUTS: dict = {}
    OUTPUTS = {"count": COUNT}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.n, self.fail_at = 0, params.integer("fail_at", 0)
        LOG.clear()   # a new run

    def step(self, t, inputs):
        self.n += 1
        LOG.append(("step", round(t, 6), self.n))
        return {"count": {"n": np.array([float(self.n)])}}

    def after_publish(self, t):
        LOG.append(("after", round(t, 6), self.n))
        if self.n == self.fail_at:
            raise RuntimeError("after_publish failure")


class Reader:
    INPUTS = {"count": COUNT}
    OUTPUTS: dict = {}

    def __init__(self, params, rng, rate_hz) -> None:
        pass

    def step(self, t, inputs):
        LOG.append(("read", round(t, 6), int(inputs["count"]["n"][0]) if "count" in inputs else None))
        return {}


def _spec(fail_at: int = 0):
    here = "tests.runtime.test_after_publish"
    return spec_with_nodes({
        "src": {"class": f"{here}:Source", "rate_hz": 100.0, "outputs": {"count": "c"}, "params": {"fail_at": fail_at}},
        "dst": {"class": f"{here}:Reader", "rate_hz": 100.0, "inputs": {"count": {"topic": "c", "max_age_s": 0.1}}},
    })


def _log(res) -> list[tuple]:
    """The LOG of the module the nodes were loaded from (the runtime imports it by name)."""
    return sys.modules[type(res.nodes["src"]).__module__].LOG


def test_after_publish_runs_once_a_tick_after_the_outputs_are_delivered():
    res = run_lockstep(_spec(), 0.03)
    assert res.exit_code == 0
    assert _log(res) == [("step", 0.0, 1), ("after", 0.0, 1), ("read", 0.0, 1),
                   ("step", 0.01, 2), ("after", 0.01, 2), ("read", 0.01, 2),
                   ("step", 0.02, 3), ("after", 0.02, 3), ("read", 0.02, 3)]


def test_an_exception_in_after_publish_stops_the_run_as_one_in_step_does():
    res = run_lockstep(_spec(fail_at=2), 0.05)
    assert res.exit_code == 1 and res.counters["src"]["errors"] == 1
    assert any(n == "src" and level == "ERROR" and "after_publish" in text for n, level, text in res.events)
    assert _log(res)[-1] == ("after", 0.01, 2)      # nothing ran after it
