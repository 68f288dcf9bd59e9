"""acados' side of the comparison: runs inside acados' own virtual environment, never in ours.

    python acados_runner.py REQUEST.json RESULT.json

Imports only the standard library, numpy, the CasADi vendored by the acados wheel and
acados_template (nothing of robot_stack). REQUEST holds a problem exported by
acados_export.py, a build folder, and a job:

- 'rti': the closed-loop-like sequence of the benchmark: for each x0 of `x0_sequence`,
  preparation (rti_phase 1), then the initial-state bounds and feedback (rti_phase 2),
  timed with perf_counter around each call (what a user's loop pays, ctypes included) and
  with acados' own time_tot; the iterate is shifted one interval after each step when
  `shift` is set (as our RTI solver does; not timed). The first `warmup` steps are not
  recorded.
- 'converge': repeated full SQP-RTI steps (rti_phase 0) at one x0 until the iterate moves
  less than `tol`: Gauss-Newton SQP with full steps, to compare with our
  solve_to_convergence.

The solver is acados' SQP_RTI with its defaults (Gauss-Newton Hessian,
PARTIAL_CONDENSING_HPIPM, ERK): only the integrator's stages / steps and the horizon are
set from the problem. A problem is generated and compiled once into its build folder
(named by the problem's hash); later runs load the compiled solver.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np


def _acados_paths() -> None:
    """Point acados_template at the wheel's install folder (its t_renderer, headers, libraries)."""
    import acados

    os.environ["ACADOS_SOURCE_DIR"] = acados.DIR
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = acados.TEMPLATE_DIR
    os.environ.setdefault("TERA_PATH", acados.TERA_PATH)
    if not os.path.isfile(acados.TERA_PATH):
        raise RuntimeError(f"the acados wheel has no t_renderer at {acados.TERA_PATH}")


def replay(program: dict, inputs: list):
    """The SX outputs of an exported instruction program evaluated on the SX `inputs`."""
    import casadi as ca

    work = [None] * max(int(program["n_work"]), 1)
    outs = [[ca.SX(0)] * len(o[2]) for o in program["outputs"]]
    for name, ins, res, const in program["code"]:
        if name == "OP_INPUT":
            work[res[0]] = inputs[ins[0]][ins[1]]
        elif name == "OP_OUTPUT":
            outs[res[0]][res[1]] = work[ins[0]]
        elif name == "OP_CONST":
            work[res[0]] = ca.SX(const)
        else:
            op = getattr(ca, name, None)
            if op is None:
                raise ValueError(f"this CasADi ({ca.__version__}) has no operation {name}")
            if len(ins) == 1:
                work[res[0]] = ca.SX.unary(op, work[ins[0]])
            elif len(ins) == 2:
                work[res[0]] = ca.SX.binary(op, work[ins[0]], work[ins[1]])
            else:
                raise ValueError(f"operation {name} with {len(ins)} operands")
    results = []
    for (n_rows, n_cols, rows, cols), nz in zip(program["outputs"], outs):
        sp = ca.Sparsity.triplet(n_rows, n_cols, rows, cols)
        results.append(ca.densify(ca.SX(sp, ca.vertcat(*nz) if nz else ca.SX(0, 1))))
    return results


def build_ocp(problem: dict, build_dir: str):
    """The AcadosOcp of an exported problem, code exported to `build_dir`."""
    import casadi as ca
    from acados.acados_template import AcadosModel, AcadosOcp

    nx, nu, n_p, N = problem["nx"], problem["nu"], problem["np"], problem["N"]
    fns = problem["functions"]
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p)
    model = AcadosModel()
    model.name = "rs_" + problem["name"]
    model.x, model.u = x, u
    model.p = p if n_p else []
    model.xdot = ca.SX.sym("xdot", nx)
    model.f_expl_expr = replay(fns["f"], [x, u, p])[0]
    model.f_impl_expr = model.xdot - model.f_expl_expr
    y = replay(fns["y"], [x, u, p])[0]
    model.cost_y_expr = y
    model.cost_y_expr_0 = y
    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = N
    ocp.cost.cost_type = ocp.cost.cost_type_0 = "NONLINEAR_LS"
    ny = int(y.shape[0])
    ocp.cost.W = ocp.cost.W_0 = np.eye(ny)
    ocp.cost.yref = ocp.cost.yref_0 = np.zeros(ny)
    if fns["y_e"] is not None:
        y_e = replay(fns["y_e"], [x, p])[0]
        model.cost_y_expr_e = y_e
        ocp.cost.cost_type_e = "NONLINEAR_LS"
        ocp.cost.W_e = np.eye(int(y_e.shape[0]))
        ocp.cost.yref_e = np.zeros(int(y_e.shape[0]))
    c = ocp.constraints
    c.x0 = np.zeros(nx)
    if problem["idxbu"]:
        c.idxbu, c.lbu, c.ubu = (np.array(problem[k]) for k in ("idxbu", "lbu", "ubu"))
    if problem["idxbx"]:
        c.idxbx, c.lbx, c.ubx = (np.array(problem[k]) for k in ("idxbx", "lbx", "ubx"))
        c.idxbx_e, c.lbx_e, c.ubx_e = (np.array(problem[k]) for k in ("idxbx", "lbx", "ubx"))
    if fns["h"] is not None:
        model.con_h_expr = replay(fns["h"], [x, u, p])[0]
        c.lh, c.uh = np.array(problem["lh"]), np.array(problem["uh"])
    if problem["idxsh"]:
        n_s = len(problem["idxsh"])
        c.idxsh = np.array(problem["idxsh"])
        c.lsh, c.ush = np.zeros(n_s), np.zeros(n_s)
        for key in ("zl", "zu", "Zl", "Zu"):
            setattr(ocp.cost, key, np.array(problem[key]))
    if fns["h_e"] is not None:
        model.con_h_expr_e = replay(fns["h_e"], [x, p])[0]
        c.lh_e, c.uh_e = np.array(problem["lh_e"]), np.array(problem["uh_e"])
    if n_p:
        ocp.parameter_values = np.array(problem["parameter_defaults"])
    o = ocp.solver_options
    o.tf = problem["T"]
    o.nlp_solver_type = "SQP_RTI"
    o.hessian_approx = "GAUSS_NEWTON"
    o.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    o.integrator_type = "ERK"
    o.sim_method_num_stages = 4
    o.sim_method_num_steps = problem["integrator_steps"]
    ocp.code_export_directory = os.path.join(build_dir, "c_generated_code")
    return ocp


def solver_for(problem: dict, build_dir: str):
    """acados' OCP solver of `problem`: generated and compiled into `build_dir` once, loaded after."""
    from acados.acados_template import AcadosOcpSolver

    os.makedirs(build_dir, exist_ok=True)
    json_file = os.path.join(build_dir, "acados_ocp.json")
    done = os.path.join(build_dir, "built")
    ocp = build_ocp(problem, build_dir)
    fresh = not os.path.isfile(done)
    t0 = time.perf_counter()
    cwd = os.getcwd()
    os.chdir(build_dir)     # acados writes some files relative to the working directory
    try:
        solver = AcadosOcpSolver(ocp, json_file=json_file, build=fresh, generate=fresh, verbose=False)
    finally:
        os.chdir(cwd)
    build_s = time.perf_counter() - t0
    if fresh:
        with open(done, "w") as f:
            f.write("ok\n")
    return solver, build_s, fresh


def _load(solver, data: dict, N: int) -> None:
    for k, pk in enumerate(data.get("parameters") or []):
        solver.set(k, "p", np.asarray(pk, float))
    guess = data["initial_guess"]
    for k in range(N + 1):
        solver.set(k, "x", np.asarray(guess["x"][k], float))
    for k in range(N):
        solver.set(k, "u", np.asarray(guess["u"][k], float))


def _set_x0(solver, x0: np.ndarray) -> None:
    solver.constraints_set(0, "lbx", x0)
    solver.constraints_set(0, "ubx", x0)


def _shift(solver, N: int) -> None:
    """Stage k takes stage k + 1's x and u (k < N - 1); x_{N-1} takes x_N; u_{N-1} and x_N are held."""
    xs = [solver.get(k, "x") for k in range(N + 1)]
    us = [solver.get(k, "u") for k in range(N)]
    for k in range(N - 1):
        solver.set(k, "x", xs[k + 1])
        solver.set(k, "u", us[k + 1])
    solver.set(N - 1, "x", xs[N])


def _trajectories(solver, N: int) -> tuple[list, list]:
    return ([solver.get(k, "x").tolist() for k in range(N + 1)], [solver.get(k, "u").tolist() for k in range(N)])


def _seconds(value) -> float:
    """A scalar statistic of acados (returned as an array of one entry)."""
    return float(np.ravel(value)[0])


def run_rti(solver, data: dict, N: int) -> dict:
    """The timed closed-loop-like sequence of the module docstring."""
    import gc

    _load(solver, data, N)
    warmup, shift = int(data.get("warmup", 0)), bool(data.get("shift", True))
    prep, fb, tot, internal, qp_iter, status, u0 = [], [], [], [], [], [], []
    gc.disable()
    try:
        for i, x0 in enumerate(data["x0_sequence"]):
            x0 = np.asarray(x0, float)
            t0 = time.perf_counter()
            solver.options_set("rti_phase", 1)
            solver.solve()
            t1 = time.perf_counter()
            t_prep = _seconds(solver.get_stats("time_tot"))
            _set_x0(solver, x0)
            solver.options_set("rti_phase", 2)
            st = solver.solve()
            u = solver.get(0, "u")
            t2 = time.perf_counter()
            t_fb = _seconds(solver.get_stats("time_tot"))
            if i >= warmup:
                prep.append((t1 - t0) * 1e3)
                fb.append((t2 - t1) * 1e3)
                tot.append((t2 - t0) * 1e3)
                internal.append((t_prep + t_fb) * 1e3)
                qp_iter.append(int(np.sum(solver.get_stats("qp_iter"))))
                status.append(int(st))
            u0.append(u.tolist())
            if shift:
                _shift(solver, N)
    finally:
        gc.enable()
    return {"preparation_ms": prep, "feedback_ms": fb, "total_ms": tot, "internal_total_ms": internal,
            "qp_iterations": qp_iter, "status": status, "u0": u0}


def run_converge(solver, data: dict, N: int) -> dict:
    """Full Gauss-Newton SQP steps at one x0 until max |change of x, u| < tol (rti_phase 0)."""
    _load(solver, data, N)
    x0 = np.asarray(data["x0"], float)
    _set_x0(solver, x0)
    for key, value in (data.get("qp_options") or {}).items():
        solver.options_set(key, float(value) if isinstance(value, float) else value)
    solver.options_set("rti_phase", 0)
    tol, max_iter = float(data.get("tol", 1e-10)), int(data.get("max_iter", 200))
    X, U = _trajectories(solver, N)
    step, it, statuses = float("inf"), 0, []
    for it in range(1, max_iter + 1):
        statuses.append(int(solver.solve()))
        X1, U1 = _trajectories(solver, N)
        step = max(float(np.max(np.abs(np.subtract(X1, X)))), float(np.max(np.abs(np.subtract(U1, U)))))
        X, U = X1, U1
        if step < tol:
            break
    return {"x": X, "u": U, "iterations": it, "step": step, "status": statuses[-1] if statuses else -1,
            "cost": float(solver.get_cost())}


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.splitlines()[2].strip(), file=sys.stderr)
        return 2
    with open(argv[1], encoding="utf-8") as f:
        request = json.load(f)
    _acados_paths()
    import casadi

    problem = request["problem"]
    solver, build_s, fresh = solver_for(problem, request["build_dir"])
    job = request["job"]
    if job == "rti":
        result = run_rti(solver, request["data"], problem["N"])
    elif job == "converge":
        result = run_converge(solver, request["data"], problem["N"])
    else:
        raise ValueError(f"unknown job {job!r}; use 'rti' or 'converge'")
    opts = solver.solver_options
    result.update({"build_s": round(build_s, 3), "compiled": fresh, "casadi": casadi.__version__,
                   "options": {k: opts.get(k) for k in ("nlp_solver_type", "hessian_approx", "qp_solver",
                                                        "qp_solver_cond_N", "hpipm_mode", "qp_solver_warm_start",
                                                        "qp_solver_iter_max", "integrator_type",
                                                        "sim_method_num_stages", "sim_method_num_steps")}})
    with open(argv[2], "w", encoding="utf-8") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
