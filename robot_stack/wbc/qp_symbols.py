"""The symbols the whole-body QP's tasks and constraints are written in.

A task or constraint builds its rows as CasADi SX expressions of
- the model terms at the symbolic state (q, v) (`ModelTerms`, robot_stack.wbc.configuration),
- the plan's parameter vector (`plan[name]`: the fields of PARAMETER_FIELDS,
  robot_stack.wbc.plan), and
- its config numbers (gains, weights, limits), registered with `settings.add(name, value)`:
  they become one more input of the generated function, set once per controller, so that
  one compiled function serves every config of the same model and frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from robot_stack.wbc.configuration import ModelTerms
from robot_stack.wbc.plan import N_PARAMETERS, PARAMETER_SLICES
from robot_stack.wbc.qp_layout import QpLayout


class SettingsVector:
    """Config numbers as one symbolic input vector: `add` returns the (n, 1) symbol of a value
    and records the value; `symbol()` / `values()` are the whole vector and its numbers."""

    def __init__(self) -> None:
        self._symbols: list[ca.SX] = []
        self._values: list[np.ndarray] = []
        self._names: set[str] = set()

    def add(self, name: str, value) -> ca.SX:
        """The symbol (n, 1) standing for `value` (a float or an (n,) array)."""
        if name in self._names:
            raise ValueError(f"setting {name!r} added twice")
        arr = np.atleast_1d(np.asarray(value, dtype=float)).reshape(-1)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"setting {name!r} must be finite, got {value}")
        self._names.add(name)
        sym = ca.SX.sym(name, arr.size)
        self._symbols.append(sym)
        self._values.append(arr)
        return sym

    def symbol(self) -> ca.SX:
        return ca.vertcat(*self._symbols) if self._symbols else ca.SX(0, 1)

    def values(self) -> np.ndarray:
        return np.concatenate(self._values) if self._values else np.zeros(0)


@dataclass
class QpSymbols:
    """What a task's or constraint's `terms` reads: layout, model terms, plan fields, settings;
    and where a constraint with per-tick inputs of its own (the self-collision rows: the
    witness points of the closest pairs) declares them (`add_input`) and any extra result
    (`add_output`), each bound to the constraint's array."""

    layout: QpLayout
    model: ModelTerms
    plan_vector: ca.SX
    settings: SettingsVector
    inputs: list[tuple[str, ca.SX, np.ndarray]] = field(default_factory=list)
    outputs: list[tuple[str, ca.SX, np.ndarray]] = field(default_factory=list)

    @classmethod
    def create(cls, layout: QpLayout, model: ModelTerms) -> "QpSymbols":
        return cls(layout, model, ca.SX.sym("plan", N_PARAMETERS), SettingsVector())

    def add_input(self, name: str, array: np.ndarray) -> ca.SX:
        """A per-tick input read from `array` (1-D (n,) or row-major 2-D (r, c)); returns its
        symbol, (n, 1) or (c, r) (column r is the array's row r)."""
        shape = (array.size, 1) if array.ndim == 1 else (array.shape[1], array.shape[0])
        sym = ca.SX.sym(name, *shape)
        self.inputs.append((name, sym, array))
        return sym

    def add_output(self, name: str, expr: ca.SX, array: np.ndarray) -> None:
        """An extra result `expr` (as many entries as `array`, column-major) written to `array`."""
        if expr.numel() != array.size:
            raise ValueError(f"output {name!r}: {expr.numel()} entries for an array of {array.size}")
        self.outputs.append((name, ca.densify(expr), array))

    def plan(self, name: str) -> ca.SX:
        """The plan field `name` (PARAMETER_FIELDS) as an (n, 1) expression."""
        return self.plan_vector[PARAMETER_SLICES[name]]
