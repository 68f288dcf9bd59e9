"""Error measurements y = a_hat - f_n(x, u): the learned error's training targets and online data.

`ErrorMeasurement(nominal, input_names, output_names)` turns the acceleration estimate
a_hat of the object (from `ConstantAccelerationFilter`) and the nominal object model's
acceleration f_n(x, u) into one sample (t, z, y): z the named input locations of the
error model, y (n_e,) the error in the units of a_hat (m/s^2 for the load, rad/s^2 for
the door). The same samples feed `robot_stack.learning.KalmanAdapter.update(z, y)`
online and, collected by `ErrorLog`, become a `robot_stack.learning.TaskData` for training.

The nominal model is a Python callable `f(x, u) -> (m,)` or a CasADi Function whose first
two inputs are x and u (further inputs, e.g. the error `e` of
`robot_stack.models.object_models.PointMassLoad.function("dynamics")`, are set to zero:
the nominal model has no error). `output_rows` picks the acceleration rows of its output
(e.g. (3, 4, 5) or (5,) of the load's x_dot = [v; v_dot], (1,) of the door's
[alpha_dot; alpha_ddot]).

Input locations: `locations(x, u) -> z` (a callable; e.g. `lambda x, u: x[2:3]` for the
load height), or z passed to `measure` directly.

Every input with NaN/inf or the wrong shape raises a ValueError naming it; nothing is
recorded then.

A CasADi nominal model is evaluated on numpy buffers bound to its argument and result slots
once (`casadi.Function.buffer()`: no DM conversions, no allocation but the returned y and z;
the extra inputs stay zero), a few microseconds a call; the numbers are `Function.call`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class ErrorSample:
    """One error measurement: stamp t [s], z (d,), y (n_e,)."""

    t: float
    z: np.ndarray
    y: np.ndarray


_FLOAT64 = np.dtype(np.float64)


def _finite_vector(x, name: str, size: int | None = None) -> np.ndarray:
    """x as a 1-D float array (itself if it is one), checked finite and of `size` entries."""
    if type(x) is np.ndarray and x.ndim == 1 and x.dtype is _FLOAT64:
        a = x
    else:
        try:
            a = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{name} must be numeric, got {x!r}") from err
    if size is not None and a.size != size:
        raise ValueError(f"{name} must have {size} entries, got shape {np.shape(x)}")
    if not all(map(math.isfinite, a.tolist())):  # (for a few entries ~5x faster than np.isfinite)
        raise ValueError(f"{name} must be finite (no NaN/inf), got {a}")
    return a


class _BoundNominal:
    """`f(x, u) -> out` of a CasADi Function (x, u, ...) -> (out, ...) on numpy buffers bound once:
    x and u copied into their slots, the further inputs zero, `out` the result buffer (dense,
    overwritten by the next call)."""

    def __init__(self, fn: ca.Function) -> None:
        if fn.n_in() < 2 or fn.n_out() < 1:
            raise ValueError(f"nominal CasADi Function {fn.name()!r} must take (x, u, ...) "
                             f"and return the acceleration; it has {fn.n_in()} inputs")
        for i in range(fn.n_in()):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"nominal CasADi Function {fn.name()!r}: input {fn.name_in(i)!r} is sparse")
        if fn.nnz_out(0) != fn.numel_out(0):
            raise ValueError(f"nominal CasADi Function {fn.name()!r}: output {fn.name_out(0)!r} is sparse")
        self.function = fn
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._x, self._u, self.out = self._args[0], self._args[1], self._res[0]
        self._buffer, self._evaluate = fn.buffer()   # kept: the buffer must outlive every evaluation
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    def _check_size(self, a: np.ndarray, name: str, i: int) -> None:
        if a.size != self._args[i].size:
            raise ValueError(f"{name} has {a.size} entries; the nominal Function "
                             f"{self.function.name()!r} takes {self.function.size_in(i)}")

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x, u: 1-D float arrays (column-major order of the Function's inputs)."""
        self._check_size(x, "x", 0)
        self._check_size(u, "u", 1)
        self._x[:] = x
        self._u[:] = u
        self._evaluate()
        return self.out


class ErrorMeasurement:
    """y = a_hat - f_n(x, u) at the named input locations z (see the module docstring)."""

    def __init__(self, nominal, input_names: Sequence[str], output_names: Sequence[str],
                 locations: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                 output_rows: Sequence[int] | None = None) -> None:
        self.input_names = [str(n) for n in input_names]
        self.output_names = [str(n) for n in output_names]
        if not self.input_names or not self.output_names:
            raise ValueError("input_names and output_names must each name at least one column")
        for names, what in ((self.input_names, "input_names"), (self.output_names, "output_names")):
            if len(set(names)) != len(names):
                raise ValueError(f"{what} must be unique, got {names}")
        if locations is not None and not callable(locations):
            raise ValueError(f"locations must be a callable (x, u) -> z, got {type(locations).__name__}")
        self.locations = locations
        self.output_rows = None if output_rows is None else [int(r) for r in output_rows]
        if self.output_rows is not None and len(self.output_rows) != len(self.output_names):
            raise ValueError(f"output_rows has {len(self.output_rows)} rows for {len(self.output_names)} outputs")
        # (an index array: numpy indexes with it ~3x faster than with the list)
        self._row_index = None if self.output_rows is None else np.array(self.output_rows, dtype=np.intp)
        self._max_row = None if self.output_rows is None else max(self.output_rows)
        self._nominal = self._wrap_nominal(nominal)
        self._n_in, self._n_out = len(self.input_names), len(self.output_names)

    @classmethod
    def from_config(cls, cfg, nominal, locations: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                    output_rows: Sequence[int] | None = None) -> "ErrorMeasurement":
        """Names from a table with `input_names` and `output_names` (lists of strings)."""
        names = {}
        for key in ("input_names", "output_names"):
            value = cfg.get(key, type=list)
            if not value or not all(isinstance(v, str) for v in value):
                raise ValueError(f"{cfg.source}: key '{cfg.path}.{key}' must be a non-empty list of strings")
            names[key] = value
        return cls(nominal, names["input_names"], names["output_names"], locations, output_rows)

    @staticmethod
    def _wrap_nominal(nominal) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """f(x (n_x,), u (n_u,)) -> (m,): for a CasADi Function its result buffer (valid until the
        next call), else a new array."""
        if isinstance(nominal, ca.Function):
            return _BoundNominal(nominal)
        if not callable(nominal):
            raise ValueError(f"nominal must be a callable f(x, u) or a casadi.Function, got {type(nominal).__name__}")
        return lambda x, u: np.asarray(nominal(x, u), dtype=float).reshape(-1)

    @property
    def input_dim(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)

    def nominal_acceleration(self, x, u) -> np.ndarray:
        """f_n(x, u) (n_e,), the selected rows of the nominal model's output."""
        return self._nominal_rows(_finite_vector(x, "x"), _finite_vector(u, "u"))

    def _nominal_rows(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """nominal_acceleration of x, u already checked by _finite_vector."""
        out = self._nominal(x, u)
        if self._row_index is not None:
            if self._max_row >= out.size:
                raise ValueError(f"output_rows {self.output_rows} exceed the nominal model's {out.size} outputs")
            out = out[self._row_index]       # (a new array)
        elif isinstance(self._nominal, _BoundNominal):
            out = out.copy()                 # (not the function's buffer)
        if out.size != self._n_out:
            raise ValueError(f"the nominal model returned {out.size} values for {self.n_outputs} outputs "
                             f"{self.output_names} (set output_rows)")
        if not all(map(math.isfinite, out.tolist())):
            raise ValueError(f"the nominal model returned non-finite values {out} at x={x}, u={u}")
        return out

    def measure(self, t: float, a_hat, x, u, z=None) -> ErrorSample:
        """One sample at t [s]: y = a_hat (n_e,) - f_n(x, u); z given or from `locations(x, u)`."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        a_hat = _finite_vector(a_hat, "a_hat", self._n_out)
        x = _finite_vector(x, "x")
        u = _finite_vector(u, "u")
        if z is None:
            if self.locations is None:
                raise ValueError("z not given and no locations(x, u) callable set")
            z = self.locations(x, u)
        z = _finite_vector(z, "z", self._n_in)
        y = a_hat - self._nominal_rows(x, u)
        return ErrorSample(t, z, y)

    def step(self, t: float, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Node form: inputs {"a_hat", "x", "u", optional "z"} -> {"stamp", "z", "y"}."""
        for key in ("a_hat", "x", "u"):
            if key not in inputs:
                raise ValueError(f"inputs must hold {key!r}")
        s = self.measure(t, inputs["a_hat"], inputs["x"], inputs["u"], inputs.get("z"))
        return {"stamp": np.array(s.t), "z": s.z, "y": s.y}


class ErrorLog:
    """Collects ErrorSamples in time order and hands them out as a TaskData."""

    def __init__(self, measurement: ErrorMeasurement) -> None:
        self.measurement = measurement
        self._t: list[float] = []
        self._z: list[np.ndarray] = []
        self._y: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._t)

    def append(self, sample: ErrorSample) -> None:
        """Add one sample (its z and y sizes must match the measurement's names)."""
        if sample.z.shape != (self.measurement.input_dim,) or sample.y.shape != (self.measurement.n_outputs,):
            raise ValueError(f"sample has z {sample.z.shape}, y {sample.y.shape}; expected "
                             f"({self.measurement.input_dim},), ({self.measurement.n_outputs},)")
        if self._t and sample.t < self._t[-1]:
            raise ValueError(f"sample at t = {sample.t} s is before the last one ({self._t[-1]} s)")
        self._t.append(sample.t)
        self._z.append(sample.z)
        self._y.append(sample.y)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (N,), z (N, d), y (N, n_e))."""
        d, n_e = self.measurement.input_dim, self.measurement.n_outputs
        if not self._t:
            return np.zeros(0), np.zeros((0, d)), np.zeros((0, n_e))
        return np.array(self._t), np.vstack(self._z), np.vstack(self._y)

    def task_data(self, name: str):
        """The collected samples as a robot_stack.learning.TaskData named `name`."""
        from robot_stack.learning.task_data import TaskData

        t, z, y = self.arrays()
        return TaskData(z=z, y=y, name=name, t=t, input_names=self.measurement.input_names,
                        output_names=self.measurement.output_names)
