"""Gauss-Newton SQP with real-time iteration (RTI) for an `Ocp`, and its reference solves.

One RTI update is split in two phases (Diehl 2005):

- `prepare()`: at the current (shifted) iterate, one code-generated call builds the
  whole horizon's QP (dynamics and constraint Jacobians, Gauss-Newton Hessian,
  gradients, bounds) straight into the QP solver's input buffers;
- `feedback(x0)`: fixes the first state's step to x0 - x_0, solves the QP (HPIPM
  through CasADi or its own binding, or proxsuite), takes the full step, returns the
  plan, then shifts the iterate one interval (warm start of the next update).

`step(x0)` = prepare (if not yet done for the current iterate and parameters) +
feedback. The real-time scheme prepares right after a feedback instead, for the next
measurement: `prepare()` then, at the next tick, `feedback(x0, reuse_preparation=True)`,
which solves the QP prepared at this iterate even if parameters were set since (they act
from the next preparation on), so that the latency from measurement to plan is the QP alone. `solve_to_convergence(x0)` iterates full SQP steps; `ipopt_solve(x0)`
and `sqpmethod_solve(x0)` solve the same discretised NLP with CasADi's Ipopt and
sqpmethod (validation, benchmarks). Parameters (error-model coefficients K,
references, weights) are values in `parameters` (n_p, N+1), set through
`set_parameter` (which marks the prepared QP stale); setting them never recompiles.

Bad input: a non-finite x0 or parameter makes `feedback` return status
'invalid_x0' / 'invalid_parameters' with the previous plan shifted; a failed QP
gives 'qp_failed' (iterate kept), and the next call restarts from the measured
state. Plans never contain NaN.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack import codegen
from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.qp_backend import make_qp
from robot_stack.mpc.solver_options import SolverOptions
from robot_stack.mpc.transcription import Transcription, build_nlp, nlp_bounds, transcribe

STATUS_OK = "ok"
STATUS_QP_FAILED = "qp_failed"
STATUS_INVALID_X0 = "invalid_x0"
STATUS_INVALID_PARAMETERS = "invalid_parameters"


@dataclass
class Plan:
    """A solver's answer: trajectories, status and timings.

    x (N+1, nx) planned states (x[0] = the x0 given), u (N, nu) planned inputs,
    s (N, ns) slacks of the soft rows; status one of 'ok', 'qp_failed', 'invalid_x0',
    'invalid_parameters' (RTI) or the NLP solver's return status; qp_status and
    qp_iterations from the QP solver; times in milliseconds; step_norm is max |dw| of
    the last step; sqp_iterations and cost (the NLP objective) are set by the SQP and
    NLP modes (cost is NaN for an RTI plan).
    """

    x: np.ndarray
    u: np.ndarray
    s: np.ndarray
    status: str
    qp_status: str = ""
    qp_iterations: int = -1
    preparation_ms: float = 0.0
    feedback_ms: float = 0.0
    sqp_iterations: int = 1
    step_norm: float = float("nan")
    cost: float = float("nan")

    @property
    def success(self) -> bool:
        return self.status == STATUS_OK

    @property
    def u0(self) -> np.ndarray:
        """The input to apply now."""
        return self.u[0].copy()

    @property
    def total_ms(self) -> float:
        return self.preparation_ms + self.feedback_ms


class RTISolver:
    """Real-time-iteration SQP for one `Ocp`; see the module docstring."""

    def __init__(self, ocp: Ocp, options: SolverOptions | None = None) -> None:
        self.options = options or SolverOptions()
        self.ocp = ocp
        compiled_before = codegen.COMPILATIONS
        self.tr: Transcription = transcribe(ocp)
        L = self.layout = self.tr.layout
        self._prep_fun = codegen.load_function(self.tr.prep, self.options.codegen)
        self.n_compilations = codegen.COMPILATIONS - compiled_before
        qp_options = self.options.hpipm if self.options.qp_solver in ("hpipm", "hpipm-ocp") else self.options.proxqp
        bounded = np.isfinite(self.tr.lbw) | np.isfinite(self.tr.ubw)
        self.qp = make_qp(L, self.tr.prep.sparsity_out("h"), self.tr.prep.sparsity_out("a"),
                          self.options.qp_solver, qp_options, bounded)

        # Persistent arrays: the iterate, parameters and bounds (inputs of the preparation).
        self.w = np.zeros(L.nv)
        self._p_flat = np.zeros(L.n_p * (L.N + 1))
        self.parameters = self._p_flat.reshape((L.n_p, L.N + 1), order="F")  # a view, column k = stage k
        self.parameters[:, :] = ocp.default_parameters()[:, None]
        self.lbw, self.ubw = self.tr.lbw.copy(), self.tr.ubw.copy()
        self._lbg_flat = np.tile(self.tr.lbg, L.N)
        self._ubg_flat = np.tile(self.tr.ubg, L.N)
        self.lbg = self._lbg_flat.reshape((L.ng, L.N), order="F")
        self.ubg = self._ubg_flat.reshape((L.ng, L.N), order="F")
        self.lbg_N, self.ubg_N = self.tr.lbg_N.copy(), self.tr.ubg_N.copy()
        self._empty = np.zeros(1)

        buf, self._prep_trigger = self._prep_fun.buffer()
        self._prep_buffer = buf
        args = {"w": self.w, "p": self._p_flat, "lbw": self.lbw, "ubw": self.ubw, "lbg": self._lbg_flat,
                "ubg": self._ubg_flat, "lbg_N": self.lbg_N, "ubg_N": self.ubg_N}
        for i, name in enumerate(self._prep_fun.name_in()):
            a = args[name]
            buf.set_arg(i, memoryview(a if a.size else self._empty))
        for i, name in enumerate(self._prep_fun.name_out()):
            buf.set_res(i, memoryview(self.qp.inputs[name]))
        self._ix0 = L.x_index(0)
        self._initialised = False
        self._prepared = False           # QP built at the current iterate with the current parameters
        self._prepared_iterate = False   # QP built at the current iterate (parameters may have changed since)
        self._restart = False
        self._last_prep_ms = 0.0
        self._nlp_solvers: dict[str, ca.Function] = {}
        self._blocks: dict[str, tuple[int, int]] = {}

    # -- parameters and initial guess --------------------------------------------------
    @property
    def N(self) -> int:
        return self.layout.N

    def set_parameter(self, name: str, value: np.ndarray | float, stages: slice | list[int] | int | None = None) -> None:
        """Set parameter block `name` on `stages` (default all 0..N): value (size,) or (n_stages, size).

        Non-finite values are stored and make the next feedback return 'invalid_parameters'.
        """
        offset, size = self._block_slice(name)
        sel = slice(None) if stages is None else stages
        target = self.parameters[offset: offset + size, sel]
        n_stages = 1 if target.ndim == 1 else target.shape[1]
        value = np.asarray(value, dtype=float)
        if value.size == size and (value.ndim <= 1 or n_stages == 1):
            column = value.reshape(size)
            if target.ndim == 1:
                target[:] = column
            else:
                target[:, :] = column[:, None]
        elif value.shape == (n_stages, size):
            target[...] = value.T
        else:
            raise ValueError(f"parameter {name!r}: value must have shape ({size},) or "
                             f"({n_stages}, {size}), got {value.shape}")
        self._prepared = False

    def _block_slice(self, name: str) -> tuple[int, int]:
        """(offset, size) of parameter block `name` (looked up once: it is set every tick)."""
        found = self._blocks.get(name)
        if found is None:
            block = self.ocp.parameter_block(name)   # KeyError naming the blocks if unknown
            found = self._blocks[name] = (block.offset, block.size)
        return found

    def get_parameter(self, name: str) -> np.ndarray:
        """The values of block `name` per stage, shape (N+1, size)."""
        block = self.ocp.parameter_block(name)
        return self.parameters[block.offset: block.offset + block.size, :].T.copy()

    def set_hard_bounds(self, which: str, lb: np.ndarray, ub: np.ndarray) -> None:
        """Replace the hard box bounds of 'inputs' (stages 0..N-1) or 'states' (stages 1..N).

        lb, ub have nu (or nx) entries, +-inf for none. With the 'proxqp' back-end the set of
        finitely bounded entries is fixed at construction; only their values may change.
        """
        L = self.layout
        n = L.nu if which == "inputs" else L.nx if which == "states" else None
        if n is None:
            raise ValueError(f"which must be 'inputs' or 'states', got {which!r}")
        lb = np.broadcast_to(np.asarray(lb, float), (n,))
        ub = np.broadcast_to(np.asarray(ub, float), (n,))
        if np.any(np.isnan(lb)) or np.any(np.isnan(ub)) or np.any(lb > ub):
            raise ValueError(f"{which} bounds must satisfy lb <= ub (no NaN)")
        stages = range(L.N) if which == "inputs" else range(1, L.N + 1)
        for k in stages:
            index = L.u_index(k) if which == "inputs" else L.x_index(k)
            self.lbw[index] = lb
            self.ubw[index] = ub
        self._prepared = False

    def set_initial_guess(self, x: np.ndarray, u: np.ndarray | None = None) -> None:
        """Trajectories to start from: x (nx,) held, or (N+1, nx); u (nu,) held or (N, nu) (default 0, clipped)."""
        L = self.layout
        X = np.broadcast_to(np.asarray(x, float), (L.N + 1, L.nx))
        U = np.zeros((L.N, L.nu)) if u is None else np.broadcast_to(np.asarray(u, float), (L.N, L.nu))
        U = np.clip(U, self.ocp.lbu, self.ocp.ubu)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            raise ValueError("initial guess x, u must be finite")
        self.w[:] = L.join(X, U)
        self._initialised = True
        self._prepared = self._prepared_iterate = False

    def plan(self, status: str = STATUS_OK) -> Plan:
        """The current iterate as a Plan (copies)."""
        X, U, S = self.layout.split(self.w)
        return Plan(X, U, S, status)

    # -- RTI -----------------------------------------------------------------------------
    def prepare(self) -> float:
        """Preparation phase at the current iterate; returns its duration in ms."""
        t0 = time.perf_counter()
        if np.all(np.isfinite(self._p_flat)):
            self._prep_trigger()
            self._prepared = self._prepared_iterate = True
        self._last_prep_ms = (time.perf_counter() - t0) * 1e3
        return self._last_prep_ms

    def feedback(self, x0: np.ndarray, reuse_preparation: bool = False) -> Plan:
        """Feedback phase for the measured state x0 (nx,): solve the prepared QP, step, shift.

        Prepares first if the QP is not prepared for the current iterate and parameters; with
        `reuse_preparation`, a QP prepared at the current iterate is solved even if parameters
        or bounds were set after it (the real-time scheme: see the module docstring)."""
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.layout.nx,):
            raise ValueError(f"x0 must have {self.layout.nx} entries, got shape {x0.shape}")
        prep_ms = 0.0
        if not np.all(np.isfinite(x0)):
            return self._reject(STATUS_INVALID_X0)
        if not np.all(np.isfinite(self._p_flat)):
            return self._reject(STATUS_INVALID_PARAMETERS)
        if not self._initialised or self._restart:
            self.set_initial_guess(x0, self.plan().u if self._initialised else None)
            self._restart = False
        if not (self._prepared or (reuse_preparation and self._prepared_iterate)):
            prep_ms = self.prepare()
        else:
            prep_ms = self._last_prep_ms
        t0 = time.perf_counter()
        ok, qp_status, qp_iter, step = self._qp_step(x0)
        plan = self.plan(STATUS_OK if ok else STATUS_QP_FAILED)
        if not ok:
            self._restart = True
        self._after_feedback()
        plan.qp_status, plan.qp_iterations, plan.step_norm = qp_status, qp_iter, step
        plan.preparation_ms = prep_ms
        plan.feedback_ms = (time.perf_counter() - t0) * 1e3
        return plan

    def step(self, x0: np.ndarray) -> Plan:
        """One RTI update: prepare (if needed) and feedback(x0)."""
        return self.feedback(x0)

    def _qp_step(self, x0: np.ndarray) -> tuple[bool, str, int, float]:
        qi = self.qp.inputs
        d0 = x0 - self.w[self._ix0]
        qi["lbx"][self._ix0] = d0
        qi["ubx"][self._ix0] = d0
        ok, status, iters = self.qp.solve()
        if not ok:
            return False, status, iters, float("nan")
        dw = self.qp.outputs["x"]
        self.w += dw
        return True, status, iters, float(np.max(np.abs(dw)))

    def _reject(self, status: str) -> Plan:
        if not self._initialised:
            L = self.layout
            return Plan(np.zeros((L.N + 1, L.nx)), np.zeros((L.N, L.nu)), np.zeros((L.N, L.ns)), status)
        plan = self.plan(status)  # the iterate: the previous plan, already shifted once
        self._after_feedback()    # and one more interval for the next call
        return plan

    def _after_feedback(self) -> None:
        self._prepared = self._prepared_iterate = False   # the iterate moved
        if self.options.shift:
            self.shift()

    def shift(self) -> None:
        """Move the iterate one interval forward (the last input is held, the last state repeated)."""
        L = self.layout
        nvk, N = L.nv_stage, L.N
        if N > 1:
            self.w[: (N - 1) * nvk] = self.w[nvk: N * nvk].copy()
        self.w[L.x_index(N - 1)] = self.w[L.x_index(N)]
        self._prepared = self._prepared_iterate = False

    # -- full SQP and reference solves -----------------------------------------------------
    def solve_to_convergence(self, x0: np.ndarray, max_iter: int | None = None, tol: float | None = None) -> Plan:
        """Gauss-Newton SQP from the current iterate until max |dw| < tol; no shift. Status 'ok' if converged."""
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.layout.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be {self.layout.nx} finite numbers")
        if not np.all(np.isfinite(self._p_flat)):
            raise ValueError("parameters contain NaN or inf")
        max_iter = max_iter or self.options.sqp_max_iter
        tol = tol or self.options.sqp_tol
        if not self._initialised:
            self.set_initial_guess(x0)
        t0 = time.perf_counter()
        step, it, status, qp_status, qp_iter = float("inf"), 0, "max_iter", "", -1
        for it in range(1, max_iter + 1):
            self.prepare()
            ok, qp_status, qp_iter, step = self._qp_step(x0)
            if not ok:
                status = STATUS_QP_FAILED
                break
            if step < tol:
                status = STATUS_OK
                break
        self._prepared = self._prepared_iterate = False
        plan = self.plan(status)
        plan.qp_status, plan.qp_iterations, plan.sqp_iterations, plan.step_norm = qp_status, qp_iter, it, step
        plan.feedback_ms = (time.perf_counter() - t0) * 1e3
        plan.cost = self.cost()
        return plan

    def cost(self, w: np.ndarray | None = None) -> float:
        """The NLP objective at w (default the current iterate) with the current parameters."""
        self._nlp_cost()
        return float(self._cost_fun(self.w if w is None else w, self._p_flat))

    def _nlp_cost(self) -> None:
        if not hasattr(self, "_nlp"):
            self._nlp, self._cost_fun = build_nlp(self.tr)

    def nlp_solver(self, solver: str) -> ca.Function:
        """The CasADi nlpsol ('ipopt' or 'sqpmethod') of the discretised NLP (built once)."""
        if solver not in self._nlp_solvers:
            self._nlp_cost()
            if solver == "ipopt":
                opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, **self.options.ipopt}
            elif solver == "sqpmethod":
                opts = {"print_time": False, "print_header": False, "print_iteration": False,
                        "print_status": False, "error_on_fail": False, **self.options.sqpmethod}
                if opts.get("qpsol") == "qrqp":
                    opts.setdefault("qpsol_options", {"print_iter": False, "print_header": False,
                                                      "error_on_fail": False})
            else:
                raise ValueError(f"solver must be 'ipopt' or 'sqpmethod', got {solver!r}")
            # Expanded (scalar) NLP functions evaluate several times faster for small models.
            opts.setdefault("expand", bool(self.ocp.expand))
            self._nlp_solvers[solver] = ca.nlpsol(f"{self.ocp.name}_{solver}", solver, self._nlp, opts)
        return self._nlp_solvers[solver]

    def nlp_solve(self, solver: str, x0: np.ndarray, initial_guess: np.ndarray | None = None,
                  lam_g0: np.ndarray | None = None) -> tuple[Plan, dict]:
        """Solve the discretised NLP with CasADi's `solver` from `initial_guess` (default: current iterate).

        Returns (plan, raw) with raw the nlpsol output dict (x, lam_g, ...); the iterate
        of the RTI solver is left unchanged.
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.layout.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be {self.layout.nx} finite numbers")
        f = self.nlp_solver(solver)
        guess = self.w.copy() if initial_guess is None else np.asarray(initial_guess, float)
        if not self._initialised and initial_guess is None:
            guess = self.layout.join(np.tile(x0, (self.N + 1, 1)), np.zeros((self.N, self.layout.nu)))
        b = nlp_bounds(self.tr, x0, self.lbw, self.ubw, self.lbg, self.ubg, self.lbg_N, self.ubg_N)
        kwargs = {"x0": guess, "p": self._p_flat, **b}
        if lam_g0 is not None:
            kwargs["lam_g0"] = lam_g0
        t0 = time.perf_counter()
        raw = f(**kwargs)
        ms = (time.perf_counter() - t0) * 1e3
        stats = f.stats()
        w = np.asarray(raw["x"]).ravel()
        X, U, S = self.layout.split(w)
        status = STATUS_OK if stats.get("success", False) else str(stats.get("return_status", "failed"))
        plan = Plan(X, U, S, status, feedback_ms=ms, sqp_iterations=int(stats.get("iter_count", -1)),
                    cost=float(raw["f"]))
        return plan, raw

    def ipopt_solve(self, x0: np.ndarray, initial_guess: np.ndarray | None = None) -> Plan:
        """Ipopt's solution of the same discretised NLP (reference for validation)."""
        return self.nlp_solve("ipopt", x0, initial_guess)[0]

    def sqpmethod_solve(self, x0: np.ndarray, initial_guess: np.ndarray | None = None) -> Plan:
        """CasADi sqpmethod's solution of the same discretised NLP (benchmark comparison)."""
        return self.nlp_solve("sqpmethod", x0, initial_guess)[0]
