"""qp_solver 'hpipm-ocp': HPIPM's OCP-QP API on the AVX2 build, against CasADi's hpipm plugin.

- the installer (extraction from a wheel, the cache folder, the manifest) and the CPU check
  run everywhere; the fallback to 'hpipm' with its one line runs with the cache pointed at
  an empty folder;
- the rest needs the libraries (`robot-stack setup hpipm`; .ci/run installs them) and is
  skipped, saying so, without them: the binding on a small LQR against a dense KKT solve;
  the QPs along RTI closed loops of every benchmark problem of robot_stack/mpc/problems and
  of the B1 + Z1 load and door OCPs (start state and RTI steps) solved by both back-ends
  with tight tolerances agree to 1e-8; RTI closed loops with 'hpipm-ocp' equal 'hpipm's
  to 1e-6 with the problems' own options.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from robot_stack.bench import mpc as bench_mpc
from robot_stack.config import Config, repo_configs_dir
from robot_stack.mpc import hpipm_libraries as libs
from robot_stack.mpc import qp_backend
from robot_stack.mpc.qp_backend import ConicQP, HpipmOcpQP, make_qp
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions

from .conftest import pendulum_ocp

REASON = libs.unavailable_reason()
needs_hpipm = pytest.mark.skipif(REASON is not None, reason=f"qp_solver 'hpipm-ocp' unavailable: {REASON}")

# Tolerances under which both back-ends reach the QP's solution to ~1e-12 (CasADi's plugin,
# with every variable boxed at +-1e6, stops on iter_max there; its iterate is accurate).
TIGHT = {"mode": "robust", "iter_max": 60, "res_g_max": 1e-12, "res_b_max": 1e-12, "res_d_max": 1e-12,
         "res_m_max": 1e-12}
AGREE = 1e-8


# -- installer, cache, CPU check (no libraries needed) ------------------------------------------
def _fake_wheel(path: Path, libraries=libs.LIBRARIES) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name in libraries:
            z.writestr(f"pkg-1.0.data/purelib/acados/install/lib/{name}", f"binary {name}")
        z.writestr("pkg-1.0.data/purelib/acados/install/include/hpipm/x.h", "header")
        z.writestr("pkg-1.0.data/purelib/casadi/__init__.py", "vendored casadi: never extracted")
    return path


def test_cache_root_honours_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("ROBOT_STACK_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert libs.cache_root() == tmp_path / "xdg" / "robot_stack"
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "own"))
    assert libs.library_dir() == tmp_path / "own" / "hpipm" / libs.WHEEL_VERSION
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.delenv("ROBOT_STACK_CACHE")
    assert libs.cache_root() == Path.home() / ".cache" / "robot_stack"


def test_install_extracts_only_the_two_libraries(monkeypatch, tmp_path):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(libs, "EXPECTED_SHA256", {})       # the fake libraries are not the pinned build
    wheel = _fake_wheel(tmp_path / "pkg-1.0-py3-none-any.whl")
    said = []
    target = libs.install(wheel=wheel, say=said.append)
    assert target == libs.library_dir()
    assert sorted(p.name for p in target.iterdir()) == sorted([*libs.LIBRARIES, libs.MANIFEST])
    assert (target / libs.HPIPM_LIBRARY).read_text() == f"binary {libs.HPIPM_LIBRARY}"
    manifest = libs.read_manifest(target)
    assert manifest["version"] == libs.WHEEL_VERSION and set(manifest["sha256"]) == set(libs.LIBRARIES)
    assert libs.installed(target)
    libs.install(wheel=wheel, say=said.append)             # a second run has nothing to do
    assert "already installed" in said[-1]
    (target / libs.BLASFEO_LIBRARY).unlink()
    assert not libs.installed(target)


def test_install_refuses_libraries_other_than_the_pinned_build(monkeypatch, tmp_path):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "cache"))
    wheel = _fake_wheel(tmp_path / "pkg-1.0-py3-none-any.whl")
    with pytest.raises(RuntimeError, match="sha256 differs"):
        libs.install(wheel=wheel, say=lambda s: None)
    assert not libs.library_dir().exists()


def test_install_refuses_a_wheel_without_the_libraries(monkeypatch, tmp_path):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "cache"))
    wheel = _fake_wheel(tmp_path / "pkg-1.0-py3-none-any.whl", libraries=[libs.HPIPM_LIBRARY])
    with pytest.raises(KeyError, match=libs.BLASFEO_LIBRARY):
        libs.install(wheel=wheel, say=lambda s: None)
    assert not libs.library_dir().exists()


def test_cpu_flags_and_the_avx2_check(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\n\nprocessor\t: 1\nflags\t: fpu\n")
    assert {"avx2", "fma"} <= libs.cpu_flags(info)
    assert libs.missing_cpu_flags({"avx2", "fma", "sse2"}) == []
    assert libs.missing_cpu_flags({"avx", "sse2"}) == ["avx2", "fma"]
    assert libs.cpu_flags(tmp_path / "absent") == set()


# -- fallback -----------------------------------------------------------------------------------
def _fallback_solver(monkeypatch, capfd) -> tuple[RTISolver, list[str]]:
    monkeypatch.setattr(qp_backend, "_FALLBACK_REPORTED", False)
    options = SolverOptions(qp_solver="hpipm-ocp")
    options.codegen = type(options.codegen)(codegen=False)
    solvers = [RTISolver(pendulum_ocp(), options) for _ in range(2)]   # two builds, one line
    lines = [line for line in capfd.readouterr().err.splitlines() if "hpipm-ocp" in line]
    return solvers[0], lines


def test_falls_back_to_casadi_hpipm_without_the_libraries(monkeypatch, tmp_path, capfd):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "empty"))
    solver, lines = _fallback_solver(monkeypatch, capfd)
    assert len(lines) == 1 and "falls back to 'hpipm'" in lines[0] and libs.SETUP_HINT in lines[0]
    assert isinstance(solver.qp, ConicQP) and solver.qp.solver == "hpipm"
    plan = solver.step(np.array([0.3, 0.0]))
    assert plan.status == "ok" and np.all(np.isfinite(plan.u))


def test_fallback_keeps_the_options_casadi_knows(monkeypatch, tmp_path, capfd):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path / "empty"))
    monkeypatch.setattr(qp_backend, "_FALLBACK_REPORTED", False)
    options = SolverOptions(qp_solver="hpipm-ocp", hpipm={"mode": "balance", "tol_stat": 1e-7, "split_step": 1})
    options.codegen = type(options.codegen)(codegen=False)
    solver = RTISolver(pendulum_ocp(), options)
    line = [x for x in capfd.readouterr().err.splitlines() if "hpipm-ocp" in x]
    assert len(line) == 1 and "['split_step'] dropped" in line[0]
    assert solver.qp.solver == "hpipm" and solver.step(np.array([0.3, 0.0])).status == "ok"


def test_falls_back_on_a_cpu_without_avx2(monkeypatch, capfd):
    monkeypatch.setattr(libs, "cpu_flags", lambda *a: {"sse2", "avx"})
    solver, lines = _fallback_solver(monkeypatch, capfd)
    assert len(lines) == 1 and "lacks AVX2/FMA" in lines[0]
    assert solver.qp.solver == "hpipm" and solver.step(np.array([0.3, 0.0])).status == "ok"


def test_the_new_backend_is_a_qp_solver_option():
    assert "hpipm-ocp" in qp_backend.QP_SOLVERS
    cfg = Config.from_dict({"qp_solver": "hpipm-ocp", "hpipm": {"mode": "speed", "iter_max": 20}})
    options = SolverOptions.from_config(cfg)
    assert options.qp_solver == "hpipm-ocp" and options.hpipm["iter_max"] == 20


# -- the binding ------------------------------------------------------------------------------------
@needs_hpipm
def test_binding_solves_a_box_constrained_lqr_like_a_dense_kkt_solve():
    """x_{k+1} = A x_k + B u_k + b with x_0 given (eliminated: stage 0 has no states),
    cost sum 0.5 (u'Ru + x'Qx), |u_0| <= 0.15 (active), against a dense KKT solve."""
    from robot_stack.mpc.hpipm_ocp import OcpQpSolver, load_library

    N, nx, nu, u_max = 4, 2, 1, 0.15
    A, B, b = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]]), np.array([0.01, -0.02])
    Q, R, x0 = np.diag([2.0, 0.5]), np.array([[0.1]]), np.array([1.0, -0.5])
    s = OcpQpSolver(load_library(), nx=[0] + [nx] * N, nu=[nu] * N + [0], nbx=[0] * (N + 1),
                    nbu=[nu] + [0] * N, ng=[0] * (N + 1),
                    options={"mode": "robust", "iter_max": 40, "res_g_max": 1e-12, "res_m_max": 1e-12})
    assert s.arg_value("iter_max") == 40 and s.arg_value("res_g_max") == 1e-12
    col = lambda M: np.ravel(M, order="F").copy()  # noqa: E731
    e, ei = np.zeros(0), np.zeros(0, np.int32)
    s.bind(A=[e] + [col(A) for _ in range(N - 1)], B=[col(B) for _ in range(N)],
           b=[A @ x0 + b] + [b.copy() for _ in range(N - 1)],
           Q=[e] + [col(Q) for _ in range(N)], S=[e] + [np.zeros(nu * nx) for _ in range(N - 1)] + [e],
           R=[col(R) for _ in range(N)] + [e], q=[e] + [np.zeros(nx) for _ in range(N)],
           r=[np.zeros(nu) for _ in range(N)] + [e],
           idxbx=[ei] * (N + 1), lbx=[e] * (N + 1), ubx=[e] * (N + 1),
           idxbu=[np.zeros(1, np.int32)] + [ei] * N, lbu=[np.array([-u_max])] + [e] * N,
           ubu=[np.array([u_max])] + [e] * N, C=[e] * (N + 1), D=[e] * (N + 1), lg=[e] * (N + 1),
           ug=[e] * (N + 1))
    u = [np.zeros(nu) for _ in range(N)] + [e]
    x = [e] + [np.zeros(nx) for _ in range(N)]
    s.bind_solution(u=u, x=x)
    s.set_all()
    status, iterations = s.solve()
    s.get_all()
    assert status == 0 and 0 < iterations <= 40
    assert s.residuals()["stat"] < 1e-10

    # dense reference over z = [u_0, x_1, u_1, x_2, ..., u_{N-1}, x_N]
    n = nu + nx
    H, E, d = np.zeros((N * n, N * n)), np.zeros((N * nx, N * n)), np.zeros(N * nx)
    for k in range(N):
        iu, ix = k * n, k * n + nu           # u_k, x_{k+1}
        H[iu:ix, iu:ix], H[ix:ix + nx, ix:ix + nx] = R, Q
        E[k * nx:(k + 1) * nx, iu:ix] = B
        E[k * nx:(k + 1) * nx, ix:ix + nx] = -np.eye(nx)
        if k:
            E[k * nx:(k + 1) * nx, ix - n: ix - nu] = A
        d[k * nx:(k + 1) * nx] = -(A @ x0 + b) if k == 0 else -b

    def kkt(rows, rhs):
        m = rows.shape[0]
        K = np.block([[H, rows.T], [rows, np.zeros((m, m))]])
        return np.linalg.solve(K, np.concatenate([np.zeros(N * n), rhs]))[:N * n]

    free = kkt(E, d)
    assert abs(free[0]) > u_max                # the bound matters: active at the solution
    z = kkt(np.vstack([E, np.eye(1, N * n)]), np.concatenate([d, [np.sign(free[0]) * u_max]]))
    mine = np.concatenate([np.concatenate([u[k], x[k + 1]]) for k in range(N)])
    np.testing.assert_allclose(mine, z, rtol=0, atol=1e-9)


ISOLATION_SCRIPT = """
import sys
import numpy as np
from robot_stack.mpc.qp_backend import ConicQP, make_qp
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions
from tests.mpc.conftest import pendulum_ocp

solver = RTISolver(pendulum_ocp(), SolverOptions(qp_solver="proxqp", codegen=SolverOptions().codegen.__class__(codegen=False)))
solver.set_initial_guess(np.array([0.3, 0.0]))
solver.prepare()
solver.qp.inputs["lbx"][:2] = solver.qp.inputs["ubx"][:2] = [0.1, -0.2]
L, sp = solver.layout, solver.tr.prep
order = ["ours", "theirs"] if sys.argv[1] == "ours-first" else ["theirs", "ours"]
built = {}
for who in order:
    if who == "ours":
        built[who] = make_qp(L, sp.sparsity_out("h"), sp.sparsity_out("a"), "hpipm-ocp", {"mode": "robust"}, None)
    else:
        built[who] = ConicQP(L, sp.sparsity_out("h"), sp.sparsity_out("a"), "hpipm", {"mode": "robust"})
for q in built.values():
    for k in q.inputs:
        if k in solver.qp.inputs:
            q.inputs[k][:] = solver.qp.inputs[k]
    assert q.solve()[0]
maps = open("/proc/self/maps").read()
libs = {line.split()[-1] for line in maps.splitlines() if line.endswith("libhpipm.so")}
print(len(libs), float(np.max(np.abs(built["ours"].outputs["x"] - built["theirs"].outputs["x"]))))
"""


@needs_hpipm
@pytest.mark.parametrize("order", ["ours-first", "theirs-first"])
def test_both_hpipm_builds_live_in_one_process(order):
    """CasADi's plugin keeps its libhpipm.so and ours ours, whichever is built first."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", ISOLATION_SCRIPT, order], cwd=root, capture_output=True,
                         text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    n_libs, diff = out.stdout.split()
    assert int(n_libs) == 2 and float(diff) < 1e-6


@needs_hpipm
def test_unknown_options_and_bad_structure_are_refused():
    ocp = pendulum_ocp()
    options = SolverOptions(qp_solver="hpipm-ocp", hpipm={"mode": "balance", "no_such_option": 1})
    options.codegen = type(options.codegen)(codegen=False)
    with pytest.raises(ValueError, match="no_such_option"):
        RTISolver(ocp, options)
    solver = RTISolver(ocp, SolverOptions(codegen=options.codegen))
    L = solver.layout
    h = ca.Sparsity.dense(L.nv, L.nv)                       # couples the stages
    with pytest.raises(ValueError, match="different stages"):
        make_qp(L, h, solver.tr.prep.sparsity_out("a"), "hpipm-ocp", {}, None)


# -- QPs of the benchmark problems and the scenarios, against CasADi's plugin ------------------------
def _record_qps(solver: RTISolver) -> list[dict]:
    """Every QP the solver's own back-end solves from now on (copies of its inputs)."""
    seen = []
    solve = solver.qp.solve

    def recording():
        seen.append({k: v.copy() for k, v in solver.qp.inputs.items()})
        return solve()

    solver.qp.solve = recording
    return seen


def _agreement(solver: RTISolver, qps: list[dict], options: dict) -> list[float]:
    """max |x_casadi - x_hpipm_ocp| per QP, both built with `options` ('hpipm-ocp' must succeed)."""
    L, sp = solver.layout, solver.tr.prep
    ours = make_qp(L, sp.sparsity_out("h"), sp.sparsity_out("a"), "hpipm-ocp", dict(options), None)
    theirs = ConicQP(L, sp.sparsity_out("h"), sp.sparsity_out("a"), "hpipm", dict(options))
    assert isinstance(ours, HpipmOcpQP)
    assert ours.masks == (options.get("mode") != "speed_abs")
    diffs = []
    for qp in qps:
        for name in ours.inputs:
            ours.inputs[name][:] = qp[name]
            theirs.inputs[name][:] = qp[name]
        ok, status, _ = ours.solve()
        theirs.solve()
        assert ok, status
        diffs.append(float(np.max(np.abs(ours.outputs["x"] - theirs.outputs["x"]))))
    return diffs


def _benchmark_problem_qps(problem: str, N: int, steps: int) -> tuple[RTISolver, list[dict]]:
    """The QPs of `steps` RTI steps (CasADi's hpipm, the VM) of a benchmark problem on its own model."""
    cfg = Config.load(repo_configs_dir() / "mpc" / "bench.toml").with_overrides(["solver.codegen.codegen=false"])
    pcfg = Config.load(repo_configs_dir() / "mpc" / f"{problem}.toml")
    ocp, x0, params = bench_mpc._scenario(problem, pcfg, N, np)
    solver = RTISolver(ocp, SolverOptions.from_config(cfg.table("solver")))
    for name, value in params.items():
        solver.set_parameter(name, value)
    solver.set_initial_guess(x0, bench_mpc._hover_guess(solver, np))
    qps = _record_qps(solver)
    x = x0.copy()
    for _ in range(steps):
        plan = solver.step(x)
        assert plan.status == "ok"
        x = bench_mpc._plant(solver, x, plan.u0, np)
    return solver, qps


@needs_hpipm
@pytest.mark.parametrize("problem, N", [("load_object", 20), ("quadrotor", 20), ("structured", 20)])
def test_benchmark_problem_qps_agree_with_casadi_hpipm(problem, N):
    solver, qps = _benchmark_problem_qps(problem, N, steps=4)
    diffs = _agreement(solver, qps, TIGHT)
    assert max(diffs) < AGREE, diffs


@needs_hpipm
def test_cart_pole_qps_agree_with_casadi_hpipm():
    from robot_stack.mpc.problems.cart_pole import CartPolePlant, cart_pole_ocp
    from robot_stack.mpc.problems.simulation import rk4_simulate

    cfg = Config.load(repo_configs_dir() / "mpc" / "cart_pole.toml")
    solver = RTISolver(cart_pole_ocp(cfg), SolverOptions.from_config(cfg.table("solver")))
    qps = _record_qps(solver)
    plant, cl = CartPolePlant(cfg), cfg.table("closed_loop")
    x = np.array(cl.vector("x0", length=4))
    for _ in range(10):    # the swing-up's first half second: soft rail rows and force bounds active
        plan = solver.step(x)
        x = rk4_simulate(plant, x, plan.u0, cl.positive("control_period_s"), cl.integer("sim_substeps"))
    diffs = _agreement(solver, qps, TIGHT)
    assert max(diffs) < AGREE, diffs


def _scenario_qps(name: str, N: int, rti_steps: int) -> tuple[RTISolver, list[dict]]:
    """The QPs of the scenario's MPC (built as its planner builds it, nominal error model):
    the solve to convergence at the start state, then `rti_steps` RTI steps from it."""
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1.controllers import nominal_model
    from robot_stack.scenarios.b1_z1.planner import ObjectPlanner

    sc = scenario(name)
    settings = sc.settings([f"ocp.N={N}", "solver.codegen.codegen=false"])
    obj = sc.object_type(settings, "run")
    q0 = obj.start_configuration()
    model, k0 = nominal_model(obj.input_names, obj.output_names)
    planner = ObjectPlanner(obj, model, q0, SolverOptions.from_config(settings.solver))
    qps = _record_qps(planner.solver)
    k0 = np.asarray(k0, float)
    assert planner.warm_up_at_start(q0, k0).status == "ok"
    v0 = np.zeros(planner.model.nv)
    object_q, object_v = obj.start_object_state(q0)
    planner.set_origin(q0, v0, object_q)
    for i in range(rti_steps):
        plan, _ = planner.step(i * planner.dt, q0, v0, object_q, object_v, k0)
        assert plan.status == "ok"
    return planner.solver, qps


@needs_hpipm
@pytest.mark.parametrize("name, N", [("b1_z1_load", 15), ("b1_z1_door", 20)])
def test_scenario_qps_agree_with_casadi_hpipm(name, N):
    solver, qps = _scenario_qps(name, N, rti_steps=3)
    assert solver.layout.ng > 0 and len(qps) >= 4
    diffs = _agreement(solver, qps, TIGHT)
    assert max(diffs) < AGREE, diffs
    # with the scenario's own options (HPIPM's absolute formulation: no masks) every QP,
    # the cold one at the start state included, is solved, to that mode's accuracy
    own = solver.options.hpipm
    assert own["mode"] == "speed_abs"
    assert max(_agreement(solver, qps, own)) < 1e-2


# -- closed loops -------------------------------------------------------------------------------
def _quadrotor_loop(qp_solver: str, steps: int = 60) -> tuple[np.ndarray, np.ndarray, list[str]]:
    pcfg = Config.load(repo_configs_dir() / "mpc" / "quadrotor.toml")
    ocp, x0, params = bench_mpc._scenario("quadrotor", pcfg, 20, np)
    options = SolverOptions(qp_solver=qp_solver)
    options.codegen = type(options.codegen)(codegen=False)
    solver = RTISolver(ocp, options)
    for name, value in params.items():
        solver.set_parameter(name, value)
    solver.set_initial_guess(x0, bench_mpc._hover_guess(solver, np))
    x, xs, us, statuses = x0.copy(), [], [], []
    for _ in range(steps):
        plan = solver.step(x)
        statuses.append(plan.status)
        x = bench_mpc._plant(solver, x, plan.u0, np)
        xs.append(x)
        us.append(plan.u0)
    assert solver.qp.solver == qp_solver
    return np.array(xs), np.array(us), statuses


@needs_hpipm
def test_quadrotor_closed_loop_equals_casadi_hpipm():
    x_old, u_old, s_old = _quadrotor_loop("hpipm")
    x_new, u_new, s_new = _quadrotor_loop("hpipm-ocp")
    assert set(s_old) == set(s_new) == {"ok"}
    np.testing.assert_allclose(x_new, x_old, rtol=0, atol=1e-6)
    np.testing.assert_allclose(u_new, u_old, rtol=0, atol=1e-6)


@needs_hpipm
def test_load_object_closed_loop_on_its_plant_equals_casadi_hpipm(load_cfg):
    from robot_stack.mpc.problems import load_object as lo

    cfg = load_cfg.with_overrides(["ocp.N=20"])
    k = lo.true_coefficients(cfg, lo.load_error_model(cfg))
    runs = {}
    for qp in ("hpipm", "hpipm-ocp"):
        options = SolverOptions.from_config(cfg.table("solver"))
        options.qp_solver = qp
        runs[qp] = lo.run_closed_loop(cfg, RTISolver(lo.load_object_ocp(cfg), options), k)
    assert set(runs["hpipm"]["statuses"]) == set(runs["hpipm-ocp"]["statuses"]) == {"ok"}
    np.testing.assert_allclose(runs["hpipm-ocp"]["x"], runs["hpipm"]["x"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(runs["hpipm-ocp"]["u"], runs["hpipm"]["u"], rtol=0, atol=1e-6)


@needs_hpipm
def test_cart_pole_swings_up_with_hpipm_ocp():
    from robot_stack.mpc.problems.cart_pole import CartPolePlant, cart_pole_ocp
    from robot_stack.mpc.problems.simulation import rk4_simulate

    cfg = Config.load(repo_configs_dir() / "mpc" / "cart_pole.toml")
    options = SolverOptions.from_config(cfg.table("solver"))
    options.qp_solver = "hpipm-ocp"
    solver = RTISolver(cart_pole_ocp(cfg), options)
    plant, cl = CartPolePlant(cfg), cfg.table("closed_loop")
    dt = cl.positive("control_period_s")
    x, thetas = np.array(cl.vector("x0", length=4)), []
    for _ in range(int(round(cl.positive("duration_s") / dt))):
        plan = solver.step(x)
        assert plan.status == "ok"
        x = rk4_simulate(plant, x, plan.u0, dt, cl.integer("sim_substeps"))
        thetas.append(x[1])
    assert np.max(np.abs(thetas)) > 0.9 * np.pi
    assert np.max(np.abs(np.array(thetas[-20:]) - np.pi)) < 0.02


def _rich_pendulum(expand: bool):
    """The tiny pendulum with every kind of row: a hard path row, a soft state bound (slacks),
    a hard state box, a terminal row; expand False builds the matrix-mode (MX) QP stage."""
    ocp = pendulum_ocp(N=6)
    th, om, tau = ocp.x[0], ocp.x[1], ocp.u[0]
    ocp.add_constraint(th + 0.05 * tau, -1.0, 1.2, name="path")
    ocp.bound_states(["om"], [-0.8], [0.8], soft=True, l1=10.0, l2=100.0)
    ocp.bound_states(["th"], [-0.4], [1.5])
    ocp.add_terminal_constraint(ca.vertcat(th, om), [0.3, -0.1], [0.7, 0.1])
    ocp.expand = expand
    return ocp


@needs_hpipm
@pytest.mark.parametrize("expand", [True, False])
def test_terminal_rows_slacks_and_changing_bounds_agree_with_casadi_hpipm(expand):
    options = SolverOptions()
    options.codegen = type(options.codegen)(codegen=False)
    solver = RTISolver(_rich_pendulum(expand), options)
    L = solver.layout
    assert L.ns == 1 and L.ng_N == 2 and L.ng == 3
    qps = _record_qps(solver)
    x = np.array([-0.3, 1.5])
    for i in range(8):
        if i == 4:   # states bounded on stages 1..N, then unbounded again: the masks follow
            solver.set_hard_bounds("states", [-1.0, -3.0], [2.0, 3.0])
        if i == 6:
            solver.set_hard_bounds("states", [-np.inf, -np.inf], [np.inf, np.inf])
        plan = solver.step(x)
        assert plan.status == "ok"
        x = plan.x[1]
    diffs = _agreement(solver, qps, TIGHT)
    assert max(diffs) < AGREE, diffs
