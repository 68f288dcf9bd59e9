"""acados on our OCPs: the export (our CasADi), the environment's bookkeeping, and acados' answers.

- always: an exported instruction program replayed (acados_runner.replay, here with our
  CasADi) equals the original function; the export maps soft rows, shared slacks and
  bounds as acados_export.py says; without the environment the bench says in one line
  that acados was skipped and how to set it up; our environment holds no acados wheel;
- with acados' environment (`robot-stack setup acados`; skipped, saying so, without it):
  acados' Gauss-Newton SQP converged at a fixed x0 equals our solve_to_convergence to
  1e-6 on load_object and on both scenario OCPs (the door with its shared slacks and soft
  rows, from a moved start state), and the bench's acados rows replay our closed loop
  (the same u0 at every step).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json

import casadi as ca
import numpy as np
import pytest

from robot_stack.bench import mpc as bench_mpc
from robot_stack.codegen import CodegenOptions
from robot_stack.config import Config, repo_configs_dir
from robot_stack.mpc import acados_environment as acados_env
from robot_stack.mpc.acados_export import (
    ACADOS_INFINITY,
    export_ocp,
    initial_guess,
    sx_program,
)
from robot_stack.mpc.acados_runner import replay
from robot_stack.mpc.problems.load_object import (
    load_error_model,
    load_object_ocp,
    true_coefficients,
)
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions

REASON = acados_env.unavailable_reason()
needs_acados = pytest.mark.skipif(REASON is not None, reason=f"acados unavailable: {REASON}")

# QP tolerances under which both SQPs reach the NLP's solution to ~1e-9
TIGHT_HPIPM = {"mode": "balance", "iter_max": 100}
TIGHT_ACADOS = {"qp_tol_stat": 1e-12, "qp_tol_eq": 1e-12, "qp_tol_ineq": 1e-12, "qp_tol_comp": 1e-12}
AGREE = 1e-6


# -- no acados needed ------------------------------------------------------------------------------
def test_replayed_program_equals_the_function():
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    shared = ca.tanh(x[1] * x[2])
    out1 = ca.sin(x) * p[0] + shared + 3.5 + ca.atan2(x[0], p[1]) + ca.fabs(x) ** 1.5
    out2 = ca.vertcat(x[0] ** 2, ca.fmax(x[1], p[1]), ca.if_else(x[0] > 0, x[1], x[2]), ca.sqrt(p[1]) * shared,
                      ca.exp(-x[2]) / (1 + x[0] ** 2), ca.fmin(ca.log(1 + x[1] ** 2), ca.cos(x[2])))
    f = ca.Function("f", [x, p], [out1, out2])
    program = json.loads(json.dumps(sx_program(f)))        # what crosses to the other process
    xs, ps = ca.SX.sym("xs", 3), ca.SX.sym("ps", 2)
    g = ca.Function("g", [xs, ps], replay(program, [xs, ps]))
    rng = np.random.default_rng(0)
    for _ in range(20):
        xv, pv = rng.normal(size=3), rng.uniform(0.1, 2.0, size=2)
        for a, b in zip(f(xv, pv), g(xv, pv)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-14)
    assert g.n_instructions() <= f.n_instructions() + 12     # shared sub-expressions stay shared


def test_program_refuses_non_sx_functions():
    x = ca.MX.sym("x", 2)
    with pytest.raises(TypeError):
        sx_program(ca.Function("m", [x], [ca.sin(x)]))


def _load_object(N: int = 10):
    cfg = Config.load(repo_configs_dir() / "mpc" / "load_object.toml").with_overrides(
        [f"ocp.N={N}", "solver.codegen.codegen=false"])
    return cfg, load_object_ocp(cfg)


def test_export_of_load_object_soft_height_and_bounds():
    cfg, ocp = _load_object()
    e = export_ocp(ocp)
    b = cfg.table("bounds")
    assert (e["nx"], e["nu"], e["np"], e["N"]) == (6, 3, ocp.n_parameters, 10)
    assert e["idxbu"] == [0, 1, 2] and e["ubu"] == [b.positive("force_max_n")] * 3
    assert e["idxbx"] == [] and e["functions"]["h_e"] is None
    # the soft height row: acados soft h row priced per dt (acados scales stage costs by dt)
    assert e["idxsh"] == [0] and e["lh"] == [b.number("height_min_m")] and e["uh"] == [b.number("height_max_m")]
    assert e["zl"] == pytest.approx([b.number("soft_l1") / ocp.dt]) and e["Zu"] == pytest.approx([b.number("soft_l2") / ocp.dt])
    # y = sqrt(w) r: 0.5 |y|^2 is our 0.5 sum w r^2
    xs, us, ps = ca.SX.sym("x", 6), ca.SX.sym("u", 3), ca.SX.sym("p", ocp.n_parameters)
    y = ca.Function("y", [xs, us, ps], replay(e["functions"]["y"], [xs, us, ps]))
    r = ca.Function("r", [ocp.x, ocp.u, ocp.p], [0.5 * ca.dot(ocp.stage_weights, ocp.stage_residual ** 2)])
    rng = np.random.default_rng(1)
    pv = ocp.default_parameters()
    xv, uv = rng.normal(size=6), rng.normal(size=3)
    assert 0.5 * float(ca.sumsqr(y(xv, uv, pv))) == pytest.approx(float(r(xv, uv, pv)), rel=1e-13)


def _bench_config() -> Config:
    """The bench's config with CasADi's virtual machine (nothing compiled in the tests)."""
    return Config.load(repo_configs_dir() / bench_mpc.DEFAULT_CONFIG).with_overrides(["solver.codegen.codegen=false"])


def _door_ocp():
    solver, _, _ = bench_mpc._scenario_solver(_bench_config(), "b1_z1_door", 15, "hpipm", np)
    return solver.ocp


def test_export_of_the_door_maps_shared_slacks_to_inputs():
    ocp = _door_ocp()
    e = export_ocp(ocp)
    shared = [c for c in ocp.constraints if c.soft and c.shared_slack]
    per_row = [c for c in ocp.constraints if c.soft and not c.shared_slack]
    assert len(shared) == 6 and e["nu"] == ocp.nu + 6 and e["nu_ocp"] == ocp.nu
    assert len(e["idxsh"]) == sum(c.size for c in per_row) >= 1
    # each shared slack is an input bounded below by 0 (and above by acados' infinity)
    assert e["idxbu"][-6:] == list(range(ocp.nu, ocp.nu + 6))
    assert e["lbu"][-6:] == [0.0] * 6 and e["ubu"][-6:] == [ACADOS_INFINITY] * 6
    assert all(abs(v) <= ACADOS_INFINITY for v in e["lh"] + e["uh"])
    # the shared slacks' columns of our S go to the extra inputs
    N, ns = ocp.N, 7
    S = np.arange(N * ns, dtype=float).reshape(N, ns)
    g = initial_guess(ocp, np.zeros((N + 1, ocp.nx)), np.zeros((N, ocp.nu)), S)
    U = np.asarray(g["u"])
    assert U.shape == (N, ocp.nu + 6)
    per_row_cols = [i for i in range(ns) if i not in _shared_columns(ocp)]
    assert len(per_row_cols) == 1 and set(U[0, ocp.nu:]) == set(S[0, _shared_columns(ocp)])


def _shared_columns(ocp):
    from robot_stack.mpc.acados_export import shared_slack_columns

    return shared_slack_columns(ocp)


def test_without_the_environment_the_bench_says_how_to_set_it_up(monkeypatch, tmp_path):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "empty"))
    reason = acados_env.unavailable_reason()
    assert reason is not None
    if "lacks" not in reason:
        assert acados_env.SETUP_HINT in reason
    run, line = bench_mpc._acados_plan(argparse.Namespace(quick=False, acados=False, no_acados=False))
    assert not run and line.startswith("skipped") and "\n" not in line
    assert bench_mpc._acados_plan(argparse.Namespace(quick=True, acados=False, no_acados=False))[0] is False
    assert bench_mpc._acados_plan(argparse.Namespace(quick=False, acados=False, no_acados=True))[0] is False
    with pytest.raises(RuntimeError, match="acados unavailable"):
        acados_env.run({})


def test_our_environment_holds_no_acados_wheel():
    with pytest.raises(importlib.metadata.PackageNotFoundError):
        importlib.metadata.distribution(acados_env.WHEEL_NAME)
    assert not ca.__version__.startswith("3.6")


# -- acados' environment needed ---------------------------------------------------------------------------
def _tight(qp: str = "hpipm") -> SolverOptions:
    return SolverOptions(qp_solver=qp, hpipm=dict(TIGHT_HPIPM), sqp_tol=1e-10, codegen=CodegenOptions(codegen=False))


def _agree(solver: RTISolver, x0: np.ndarray, w_start: np.ndarray) -> tuple[float, float, int, int]:
    from robot_stack.mpc import acados_comparison

    solver.w[:] = w_start
    ours = solver.solve_to_convergence(x0, tol=1e-10)
    assert ours.success
    theirs = acados_comparison.converge(solver, x0, initial_w=w_start, tol=1e-10, qp_options=TIGHT_ACADOS)
    assert theirs["status"] == 0 and theirs["step"] < 1e-8
    dx = float(np.max(np.abs(theirs["x"] - ours.x)))
    du = float(np.max(np.abs(theirs["u"][:, : solver.ocp.nu] - ours.u)))
    return dx, du, ours.sqp_iterations, theirs["iterations"]


@needs_acados
def test_acados_converges_to_our_solution_on_load_object():
    cfg, ocp = _load_object()
    solver = RTISolver(ocp, _tight())
    ref = np.zeros(6)
    ref[2] = 0.8
    solver.set_parameter("x_ref", ref)
    solver.set_parameter("K", true_coefficients(cfg, load_error_model(cfg)))
    x0 = np.array(cfg.table("closed_loop").vector("x0", length=6))
    solver.set_initial_guess(x0, solver.get_parameter("u_ref")[0])
    dx, du, ours_it, theirs_it = _agree(solver, x0, solver.w.copy())
    assert ours_it > 3 and theirs_it > 3      # a real solve, not a check of the start
    assert dx < AGREE and du < AGREE


def _scenario_solver(problem: str, N: int) -> tuple[RTISolver, np.ndarray]:
    """The scenario's MPC as the benchmark builds it (converged at its start), with tight QPs."""
    def tight(options) -> None:
        options.hpipm, options.sqp_tol = dict(TIGHT_HPIPM), 1e-10
        options.codegen = CodegenOptions(codegen=False)

    solver, x0, _ = bench_mpc._scenario_solver(_bench_config(), problem, N, "hpipm", np, tight)
    return solver, x0


@needs_acados
@pytest.mark.parametrize("problem", bench_mpc.SCENARIO_PROBLEMS)
def test_acados_converges_to_our_solution_on_the_scenario_ocp(problem):
    solver, x0 = _scenario_solver(problem, 15)
    w_start = solver.w.copy()
    moved = x0.copy()
    moved[0:3] += [0.03, -0.02, 0.02]        # the base 3-4 cm away from the converged start
    moved[6:9] += [0.1, 0.05, -0.05]         # and moving
    dx, du, ours_it, theirs_it = _agree(solver, moved, w_start)
    assert ours_it > 2 and theirs_it > 2
    assert dx < AGREE and du < AGREE


@needs_acados
def test_bench_rows_replay_our_closed_loop(capsys):
    parser = argparse.ArgumentParser()
    bench_mpc.add_arguments(parser)
    args = parser.parse_args([
        "--quick", "--json", "--acados", "--no-scenarios", "--set", "bench.quick.problems=['load_object']",
        "--set", "bench.quick.sizes=[10]", "--set", "bench.quick.rti_steps=5", "--set", "bench.quick.nlp_steps=1",
        "--set", "bench.quick.warmup_steps=1", "--set", "solver.codegen.codegen=false"])
    assert bench_mpc.run(args) == 0
    captured = capsys.readouterr()
    assert "acados: comma-deps-acados" in captured.err
    records = json.loads(captured.out)
    rows = {r["phase"]: r for r in records if r["solver"] == bench_mpc.ACADOS}
    assert set(rows) == {"preparation", "feedback", "total"}
    total = rows["total"]
    assert total["samples"] == 5 and total["failures"] == 0 and 0 < total["median_ms"] <= total["p99_ms"]
    assert total["qp_backend"] == "PARTIAL_CONDENSING_HPIPM"
    assert total["acados_options"]["nlp_solver_type"] == "SQP_RTI"
    assert total["u0_max_abs_diff"] < 1e-4      # the same plans, to the QP tolerances of the bench
    lines = bench_mpc._checks(records)
    assert any(line.startswith("ours/acados load_object N=10:") for line in lines)
