"""Our RTI solver's problem solved by acados, in acados' own environment (see acados_runner.py).

`rti_sequence` times acados' SQP-RTI on the x0 sequence of one of our closed loops, from
the same initial iterate and parameters; `converge` runs acados' full Gauss-Newton SQP at
one x0. Both export the solver's `Ocp` (acados_export.py) and its current parameter
values; the compiled acados solver is cached per exported problem.
"""

from __future__ import annotations

import numpy as np

from robot_stack.mpc import acados_environment as env
from robot_stack.mpc.acados_export import export_ocp, initial_guess, problem_key
from robot_stack.mpc.rti_solver import RTISolver


def _request(solver: RTISolver, job: str, w: np.ndarray | None, data: dict) -> dict:
    problem = export_ocp(solver.ocp)
    key = problem_key(problem, env.RUNNER.read_text(encoding="utf-8"), env.WHEEL_VERSION)
    X, U, S = solver.layout.split(solver.w if w is None else w)
    data = {"parameters": solver.parameters.T.tolist(), "initial_guess": initial_guess(solver.ocp, X, U, S), **data}
    return {"problem": problem, "build_dir": str(env.solvers_dir() / f"{solver.ocp.name}_{key}"), "job": job,
            "data": data}


def rti_sequence(solver: RTISolver, x0_sequence: np.ndarray, initial_w: np.ndarray | None = None,
                 warmup: int = 0, shift: bool = True) -> dict:
    """acados' RTI steps along `x0_sequence` (steps, nx) from `initial_w` (default: the solver's iterate).

    Returns per recorded step preparation_ms, feedback_ms, total_ms (wall clock around
    acados' calls), internal_total_ms (acados' time_tot), qp_iterations, status, and u0 of
    every step; build_s, compiled, options, casadi (acados' CasADi version).
    """
    data = {"x0_sequence": np.asarray(x0_sequence, float).tolist(), "warmup": int(warmup), "shift": bool(shift)}
    return env.run(_request(solver, "rti", initial_w, data))


def converge(solver: RTISolver, x0: np.ndarray, initial_w: np.ndarray | None = None, tol: float = 1e-10,
             max_iter: int = 200, qp_options: dict | None = None) -> dict:
    """acados' Gauss-Newton SQP (full steps) at x0 until the iterate moves less than `tol`.

    Returns x (N+1, nx), u (N, nu + shared slacks), iterations, step, status, cost.
    `qp_options`: acados solver options set before (e.g. {'qp_tol_stat': 1e-12}).
    """
    data = {"x0": np.asarray(x0, float).tolist(), "tol": float(tol), "max_iter": int(max_iter),
            "qp_options": qp_options or {}}
    result = env.run(_request(solver, "converge", initial_w, data))
    result["x"], result["u"] = np.asarray(result["x"]), np.asarray(result["u"])
    return result
