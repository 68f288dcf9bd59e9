"""Code generation: compiled = VM, compile cache (in-process and across processes), no recompiles."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robot_stack import codegen
from robot_stack.codegen import CodegenOptions, CompilerNotFoundError
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions

from .conftest import pendulum_ocp

REPO = Path(__file__).resolve().parents[2]

SECOND_PROCESS = """
import json, sys
from robot_stack import codegen
from robot_stack.codegen import CodegenOptions
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions
sys.path.insert(0, {tests!r})
from conftest import pendulum_ocp
s = RTISolver(pendulum_ocp(), SolverOptions(codegen=CodegenOptions(cache_dir={cache!r})))
plan = s.solve_to_convergence([0.0, 0.0])
print(json.dumps({{"compilations": codegen.COMPILATIONS, "hits": codegen.CACHE_HITS,
                  "u0": plan.u[0].tolist()}}))
"""


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """One compiled solver for the module (a few seconds of gcc), with its cache dir."""
    cache = str(tmp_path_factory.mktemp("mpc_cache"))
    before = codegen.COMPILATIONS
    solver = RTISolver(pendulum_ocp(), SolverOptions(codegen=CodegenOptions(cache_dir=cache)))
    assert codegen.COMPILATIONS == before + 1 and solver.n_compilations == 1
    return solver, cache


def test_compiled_preparation_equals_vm(compiled):
    solver, _ = compiled
    rng = np.random.default_rng(1)
    w = rng.normal(size=solver.layout.nv)
    args = [w, solver.parameters, solver.lbw, solver.ubw, solver.lbg, solver.ubg, solver.lbg_N, solver.ubg_N]
    for a, b in zip(solver._prep_fun(*args), solver.tr.prep(*args)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-13)


def test_parameter_changes_never_recompile(compiled):
    solver, cache = compiled
    count = codegen.COMPILATIONS
    x0 = np.array([0.0, 0.0])
    first = solver.solve_to_convergence(x0)
    solver.set_parameter("ref", 1.0)
    moved = solver.solve_to_convergence(x0)
    solver.set_parameter("w", [1.0, 1.0, 10.0])
    heavier_input = solver.solve_to_convergence(x0)
    for _ in range(3):
        solver.step(x0)
    assert codegen.COMPILATIONS == count
    # ... and the parameters did act: a higher reference lifts the end state, a higher input
    # weight lowers the effort.
    assert moved.x[-1, 0] > first.x[-1, 0] + 0.1
    assert np.sum(heavier_input.u ** 2) < np.sum(moved.u ** 2)
    # A second solver from the same OCP in this process loads the cached library.
    hits = codegen.CACHE_HITS
    again = RTISolver(pendulum_ocp(), SolverOptions(codegen=CodegenOptions(cache_dir=cache)))
    assert codegen.COMPILATIONS == count and codegen.CACHE_HITS == hits + 1 and again.n_compilations == 0


def test_second_process_finds_the_cache(compiled):
    solver, cache = compiled
    script = SECOND_PROCESS.format(tests=str(Path(__file__).parent), cache=cache)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO,
                         env=env, timeout=120, check=True)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["compilations"] == 0 and report["hits"] == 1
    solver.set_parameter("ref", 0.5)
    solver.set_parameter("w", [10.0, 1.0, 0.1])
    solver.set_initial_guess([0.0, 0.0])
    here = solver.solve_to_convergence([0.0, 0.0])
    np.testing.assert_allclose(report["u0"], here.u[0], atol=1e-8)


def test_missing_compiler_is_a_clear_error(tmp_path):
    opts = SolverOptions(codegen=CodegenOptions(compiler="no-such-cc-robot-stack", cache_dir=str(tmp_path)))
    with pytest.raises(CompilerNotFoundError, match="no-such-cc-robot-stack.*codegen = false"):
        RTISolver(pendulum_ocp(), opts)


def test_vm_switch_needs_no_compiler(tmp_path):
    before = codegen.COMPILATIONS
    opts = SolverOptions(codegen=CodegenOptions(codegen=False, compiler="no-such-cc-robot-stack"))
    plan = RTISolver(pendulum_ocp(), opts).step([0.0, 0.0])
    assert plan.success and codegen.COMPILATIONS == before


@pytest.mark.slow
def test_compiled_closed_loop_equals_vm_closed_loop(load_cfg, tmp_path):
    """The load's closed loop with generated C (gcc) and with the CasADi VM: same trajectory."""
    from robot_stack.mpc.problems import load_object as lo

    k = lo.true_coefficients(load_cfg, lo.load_error_model(load_cfg))
    runs = []
    for use_codegen in (True, False):
        opts = SolverOptions.from_config(load_cfg.table("solver"))
        opts.codegen = CodegenOptions(codegen=use_codegen, cache_dir=str(tmp_path))
        runs.append(lo.run_closed_loop(load_cfg, RTISolver(lo.load_object_ocp(load_cfg), opts), k))
    np.testing.assert_allclose(runs[0]["x"], runs[1]["x"], atol=1e-9)
    assert runs[0]["cost"] == pytest.approx(runs[1]["cost"], rel=1e-9)


def test_a_compiler_past_its_timeout_is_killed_with_its_children(tmp_path):
    """On a timeout the whole compiler process group dies (gcc's cc1 used to live on)."""
    import casadi as ca

    from robot_stack.codegen import compile_functions

    child_pid = tmp_path / "child.pid"
    fake = tmp_path / "slow-cc"
    fake.write_text(f'#!/bin/sh\n[ "$1" = "--version" ] && {{ echo slow-cc 1.0; exit 0; }}\n'
                    f"sleep 60 &\necho $! > {child_pid}\nwait\n")
    fake.chmod(0o755)
    x = ca.SX.sym("x")
    f = ca.Function("slow_f", [x], [x * x])
    with pytest.raises(RuntimeError, match="took longer than 0.5 s"):
        compile_functions([f], CodegenOptions(compiler=str(fake), cache_dir=str(tmp_path / "cache"), timeout_s=0.5))
    pid = int(child_pid.read_text())
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        with open(f"/proc/{pid}/stat") as stat:  # a zombie waiting for its (dead) parent counts as gone
            if stat.read().split()[2] == "Z":
                break
        time.sleep(0.05)
    else:
        pytest.fail(f"the compiler's child {pid} outlived the timeout")
