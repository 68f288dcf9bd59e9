"""A CasADi Function evaluated numerically on persistent numpy buffers.

Calling a `casadi.Function` from Python with numpy arrays converts every argument and result
to a DM: ~40-80 us a call on this project's machines, too much for a 400 Hz or 1 kHz loop
that calls a small model a few times per tick. `NumericFunction` binds numpy arrays to the
Function's argument and result slots once (`Function.buffer()`), copies the call's arguments
into them and evaluates in place (~1-3 us for a small SX Function). Same numbers as
`Function.call` to the last bit: the same evaluation runs.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


class NumericFunction:
    """`fn(*args) -> tuple of (numel_out_i,) arrays` for a Function with dense inputs and outputs.

    Arguments may be floats or array-likes with the input's number of entries (column-major,
    as CasADi reads them); omitted trailing arguments are zero. The returned arrays are
    copies unless `copy=False` was given, in which case they are the buffers themselves and
    the next call overwrites them.
    """

    def __init__(self, fn: ca.Function, copy: bool = True) -> None:
        if not isinstance(fn, ca.Function):
            raise TypeError(f"NumericFunction needs a casadi.Function, got {type(fn).__name__}")
        for i in range(fn.n_in()):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"Function {fn.name()!r}: input {fn.name_in(i)!r} is sparse; only dense inputs")
        for i in range(fn.n_out()):
            if fn.nnz_out(i) != fn.numel_out(i):
                raise ValueError(f"Function {fn.name()!r}: output {fn.name_out(i)!r} is sparse; only dense outputs")
        self.function = fn
        self.copy = copy
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        # the buffer must outlive every evaluation: kept on the instance with its evaluator
        self._buffer, self._evaluate = fn.buffer()
        self._n_set = 0  # inputs [n_set:] are zero (the slots a call may have written come first)
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    @property
    def name(self) -> str:
        return self.function.name()

    def input_size(self, i: int) -> int:
        """Number of entries of input i."""
        return self._args[i].size

    def __call__(self, *args: Any) -> tuple[np.ndarray, ...]:
        if len(args) > len(self._args):
            raise ValueError(f"Function {self.name!r} takes {len(self._args)} inputs, got {len(args)}")
        self._n_set = max(self._n_set, len(args))  # (before writing: a bad input raises half-way)
        for i, (slot, value) in enumerate(zip(self._args, args)):
            if isinstance(value, (float, int)):
                if slot.size != 1:
                    raise ValueError(f"Function {self.name!r}: input {i} has {slot.size} entries, got a scalar")
                slot[0] = value
                continue
            a = np.asarray(value, dtype=float)
            if a.size != slot.size:
                raise ValueError(f"Function {self.name!r}: input {i} ({self.function.name_in(i)!r}) has "
                                 f"{slot.size} entries, got shape {a.shape}")
            # a 1-D array is already in column-major order (reshape(order=) costs ~1 us a call)
            slot[:] = a if a.ndim == 1 else a.reshape(-1, order="F")
        # omitted trailing inputs are zero: clear only the slots an earlier call set (~1 us each)
        for slot in self._args[len(args):self._n_set]:
            slot[:] = 0.0
        self._n_set = len(args)
        self._evaluate()
        return tuple([r.copy() for r in self._res]) if self.copy else tuple(self._res)
