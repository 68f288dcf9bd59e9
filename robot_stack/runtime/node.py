"""The node interface: a plain object stepped by the runtime, with no clock of its own.

A node class declares its ports as class attributes and is built from its params:

    class MyNode:
        INPUTS = {"state": STATE_SCHEMA}        # port -> Schema it reads
        OUTPUTS = {"command": COMMAND_SCHEMA}   # port -> Schema it writes
        STAMP_FROM = "state"                    # outputs carry this input's stamps (optional)

        def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float): ...
        def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]: ...
        def after_publish(self, t: float) -> None: ...  # optional, see below
        def scalars(self) -> dict[str, float]: ...   # optional, logged every tick
        def close(self) -> None: ...                 # optional

`t` is the tick time in seconds on the process set's clock. `inputs` holds only
fresh inputs: a port that never received a message, or whose newest message is
older than its configured `max_age_s`, is absent, and the node takes its
documented fallback. `step` returns field arrays per output port; the runtime adds
sequence numbers and stamps. A port absent from the returned dict is not published
this tick.

`after_publish(t)`, if the node has it, runs right after the tick's outputs are handed to
the transport (in lockstep: delivered), as part of the same tick (its time counts in the
tick's compute and deadline): work whose result only the next tick needs, done off the
path of this tick's outputs (a plant steps its physics to the next tick there, so that its
reading leaves as soon as the tick starts).
"""

from __future__ import annotations

import importlib
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from robot_stack.config import Config
from robot_stack.runtime.messages import Message, Schema


@runtime_checkable
class Node(Protocol):
    INPUTS: Mapping[str, Schema]
    OUTPUTS: Mapping[str, Schema]

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]: ...


def load_node_class(path: str) -> type:
    """Import `package.module:ClassName` (or `package.module.ClassName`); ValueError naming the path."""
    if ":" in path:
        module_name, _, class_name = path.partition(":")
    else:
        module_name, _, class_name = path.rpartition(".")
    if not module_name or not class_name:
        raise ValueError(f"node class {path!r} is not of the form 'package.module:ClassName'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"node class {path!r}: cannot import module {module_name!r}: {exc}") from exc
    cls = getattr(module, class_name, None)
    if cls is None or not isinstance(cls, type):
        raise ValueError(f"node class {path!r}: module {module_name!r} has no class {class_name!r}")
    for attr in ("INPUTS", "OUTPUTS"):
        ports = getattr(cls, attr, None)
        if not isinstance(ports, Mapping) or not all(isinstance(v, Schema) for v in ports.values()):
            raise ValueError(f"node class {path!r}: {attr} must be a dict of port -> Schema")
    if not callable(getattr(cls, "step", None)):
        raise ValueError(f"node class {path!r} has no step(t, inputs) method")
    return cls


def build_node(cls: type, params: Config, seed: int, rate_hz: float) -> Any:
    """Instantiate a node class with its params, a seeded generator and its rate."""
    return cls(params, np.random.default_rng(seed), rate_hz)
