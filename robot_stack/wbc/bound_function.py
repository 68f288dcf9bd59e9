"""A CasADi Function evaluated on numpy arrays it was bound to once: no copies a call.

`BoundFunction(fn, inputs, outputs)` binds each argument and result slot of `fn` (dense)
to a given C-contiguous float64 array (a view is fine, e.g. the first rows of a larger
matrix), so that `call()` reads the current contents of the input arrays and writes the
results in place (~1 us of overhead). The arrays are kept referenced by the object.
A result that is a matrix is written column-major: a (c, r) result fills a row-major
(r, c) array with its transpose.
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np


class BoundFunction:
    """`call()` evaluates `fn` from `inputs` into `outputs` (arrays of fn's nnz per slot)."""

    def __init__(self, fn: ca.Function, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]) -> None:
        if len(inputs) != fn.n_in() or len(outputs) != fn.n_out():
            raise ValueError(f"Function {fn.name()!r} has {fn.n_in()} inputs and {fn.n_out()} outputs, "
                             f"got {len(inputs)} and {len(outputs)} arrays")
        self.function = fn
        self.inputs, self.outputs = list(inputs), list(outputs)
        for kind, arrays, n_of, nnz_of, name_of in (
                ("input", self.inputs, fn.numel_in, fn.nnz_in, fn.name_in),
                ("output", self.outputs, fn.numel_out, fn.nnz_out, fn.name_out)):
            for i, a in enumerate(arrays):
                if nnz_of(i) != n_of(i):
                    raise ValueError(f"Function {fn.name()!r}: {kind} {name_of(i)!r} is sparse; only dense slots")
                if not isinstance(a, np.ndarray) or a.dtype != np.float64 or not a.flags.c_contiguous:
                    raise ValueError(f"{kind} {name_of(i)!r}: needs a C-contiguous float64 array")
                if a.size != n_of(i):
                    raise ValueError(f"{kind} {name_of(i)!r} has {n_of(i)} entries, the array {a.size}")
        self._buffer, self._evaluate = fn.buffer()
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(a.reshape(-1)))

    def __call__(self) -> None:
        self._evaluate()
