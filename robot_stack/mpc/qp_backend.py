"""The structured QP of one SQP step, solved through CasADi's conic interface (HPIPM or proxsuite).

The solver is built once for the fixed sparsity of H and A and called through
`conic.wrap().buffer()` on persistent numpy arrays: the preparation function
writes the QP data straight into `inputs[...]`, the solution appears in
`outputs["x"]`; no array is allocated per call.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot_stack.mpc.transcription import Layout

QP_SOLVERS = ("hpipm", "proxqp")
# HPIPM as wrapped by CasADi fails to converge with its default infinity (1e8);
# bounds beyond this magnitude are treated as absent.
HPIPM_MAX_INF = 1e6


class StructuredQP:
    """min 0.5 dw'H dw + g'dw  s.t. lba <= A dw <= uba, lbx <= dw <= ubx, for one Layout."""

    def __init__(self, layout: Layout, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity,
                 solver: str = "hpipm", solver_options: dict | None = None) -> None:
        if solver not in QP_SOLVERS:
            raise ValueError(f"qp solver {solver!r} unknown; use one of {QP_SOLVERS}")
        opts: dict = {"error_on_fail": False}
        solver_options = dict(solver_options or {})
        if solver == "hpipm":
            inf = float(solver_options.pop("inf", HPIPM_MAX_INF))
            if inf > HPIPM_MAX_INF:
                raise ValueError(f"hpipm inf must be <= {HPIPM_MAX_INF:g} (larger values stall HPIPM)")
            opts.update(layout.hpipm_structure())
            opts["inf"] = inf
            opts["hpipm"] = solver_options
        else:
            opts["proxqp"] = solver_options
        self.solver = solver
        self.layout = layout
        conic = ca.conic(f"qp_{solver}", solver, {"h": h_sparsity, "a": a_sparsity}, opts)
        self._fun = conic.wrap()
        self._buffer, self._trigger = self._fun.buffer()
        self.inputs: dict[str, np.ndarray] = {}
        self.outputs: dict[str, np.ndarray] = {}
        for i, name in enumerate(self._fun.name_in()):
            # Every input gets memory, also the empty ones (a NULL pointer crashes HPIPM).
            self.inputs[name] = np.zeros(max(self._fun.nnz_in(i), 1))
            self._buffer.set_arg(i, memoryview(self.inputs[name]))
        for i, name in enumerate(self._fun.name_out()):
            self.outputs[name] = np.zeros(max(self._fun.nnz_out(i), 1))
            self._buffer.set_res(i, memoryview(self.outputs[name]))

    def solve(self) -> tuple[bool, str, int]:
        """Solve with the current inputs; (success, solver status, iterations). Result in outputs['x']."""
        self._trigger()
        stats = self._buffer.stats()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(self.outputs["x"])))
        return ok, str(stats.get("return_status", "")), int(stats.get("iter_count", -1))
