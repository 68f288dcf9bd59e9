"""Nodes for exercising the runtime's fault handling (used by tests; handy for trying a launch config).

`TickSource` publishes its tick count; `RaiseAfter` reads it and raises after `ticks` ticks;
`HangAfter` reads it and, after `ticks` ticks, spins in its step forever (a hung control loop:
its heartbeat stops while its Zenoh threads and liveliness token live on); `CountSink` reads
it and counts what it used (fault-injection runs, [faults.TOPIC] of the launch config).
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config
from robot_stack.runtime.messages import Message, Schema

COUNT = Schema("fault/count", 1, {"n": (1,)}, finite=("n",))


class TickSource:
    INPUTS: dict = {}
    OUTPUTS = {"count": COUNT}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.n = 0

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        self.n += 1
        return {"count": {"n": np.array([float(self.n)])}}


class _FailAfter:
    """Reads the count; after `ticks` ticks each step calls `fail()`."""

    INPUTS = {"count": COUNT}
    OUTPUTS: dict = {}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.limit = params.integer("ticks", min=1)
        self.n = 0

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        self.n += 1
        if self.n > self.limit:
            self.fail()
        return {}

    def fail(self) -> None:
        raise NotImplementedError


class RaiseAfter(_FailAfter):
    def fail(self) -> None:
        raise RuntimeError(f"RaiseAfter: deliberate failure at tick {self.n}")


class HangAfter(_FailAfter):
    def fail(self) -> None:
        spin_forever()


def spin_forever() -> None:
    """A busy loop that never returns (the stack a hung node's dump should show)."""
    while True:
        pass


class CountSink:
    """Reads the count and keeps what it saw: scalars `last` (the newest count) and `used` (ticks
    with a count it had not seen), for fault-injection runs."""

    INPUTS = {"count": COUNT}
    OUTPUTS: dict = {}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.last = 0.0
        self.used = 0

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("count")
        if msg is not None and float(msg["n"][0]) != self.last:
            self.last = float(msg["n"][0])
            self.used += 1
        return {}

    def scalars(self) -> dict[str, float]:
        return {"last": self.last, "used": float(self.used)}
