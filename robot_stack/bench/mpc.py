"""`robot-stack bench mpc`: RTI preparation / feedback times vs Ipopt and sqpmethod.

For each problem (the 1 kg load, a 12-state quadrotor, a 32-state / 33-input
problem of the quadruped manipulator's size) and horizon N, a closed loop runs on
the OCP's own discrete model: RTI with each QP back-end of the config (HPIPM
through CasADi, proxsuite) and with 'hpipm-ocp' (HPIPM's own AVX2 build called
directly, added beside 'hpipm' when the config does not list it; its rows are left
out, with a line saying why, where it would fall back to 'hpipm'), timed per
phase, then CasADi's Ipopt and sqpmethod solving the same discretised NLP, each
solve warm-started from the previous one. Then the scenarios' MPCs: the B1 + Z1
load and door OCPs (SCENARIO_PROBLEMS, at N = 15 and 20; N = 15 with --quick),
built as their planner builds them (nominal error model, the start posture, the
scenario's [solver] table with the benchmark's [solver.codegen]), solved to
convergence at the start state, then RTI on their own model with the start
parameters held (no NLP solvers). Beside them, acados' SQP-RTI (its defaults:
Gauss-Newton, PARTIAL_CONDENSING_HPIPM, ERK; rows 'rti-acados') on the same exported
OCP, run in acados' own environment (`robot-stack setup acados`; one line says it was
skipped where that is not set up, and --quick runs it only with --acados): the x0
sequence of our closed loop, the same initial iterate and parameters, timed per phase
(robot_stack/mpc/acados_comparison.py); a line per case gives ours / acados. Prints the
machine, the configuration and a table of median / p99 milliseconds; `--json` prints
the records instead (the machine and configuration then go to stderr). Compiled
functions (ours and acados' solvers) are cached, so a rerun compiles nothing.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

DEFAULT_CONFIG = "mpc/bench.toml"
# the scenarios' MPC problems and their horizons (--quick: the first)
SCENARIO_PROBLEMS = ("b1_z1_load", "b1_z1_door")
SCENARIO_SIZES = (15, 20)
NEW_QP = "hpipm-ocp"
ACADOS = "rti-acados"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, help=f"benchmark TOML (default configs/{DEFAULT_CONFIG})")
    parser.add_argument("--json", action="store_true", help="print the records as a JSON list")
    parser.add_argument("--quick", action="store_true", help="a smoke run: few sizes and steps")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set solver.codegen.codegen=false")
    parser.add_argument("--no-scenarios", action="store_true",
                        help=f"skip the scenario OCPs ({', '.join(SCENARIO_PROBLEMS)})")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--acados", action="store_true", help="run acados' rows with --quick too")
    group.add_argument("--no-acados", action="store_true", help="do not run acados' rows")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from robot_stack.machine import machine_info, machine_line
    from robot_stack.config import Config, repo_configs_dir

    path = Path(args.config) if args.config else repo_configs_dir() / DEFAULT_CONFIG
    cfg = Config.load(path)
    if args.set:
        cfg = cfg.with_overrides(args.set)
    plan = _bench_plan(cfg, args.quick)
    if args.no_scenarios:
        plan["scenarios"] = []
    plan["acados"], acados_line = _acados_plan(args)
    out = sys.stderr if args.json else sys.stdout
    print(machine_line(), file=out)
    print(f"config: {cfg.source}{' (--quick)' if args.quick else ''} | problems {plan['problems']} | "
          f"N {plan['sizes']} | scenarios {plan['scenarios']} at N {plan['scenario_sizes']} | "
          f"QP back-ends {plan['qp_solvers']} | RTI steps {plan['rti_steps']} (+{plan['warmup_steps']} warm-up) | "
          f"NLP solves {plan['nlp_steps']} | solver {cfg.table('solver').to_dict()}", file=out)
    print(f"{NEW_QP}: {_new_qp_line()}", file=out)
    print(f"acados: {acados_line}", file=out)
    for problem in plan["scenarios"]:
        print(f"scenario {problem}: solver {_scenario_solver_table(problem)} "
              f"(codegen from the benchmark's [solver.codegen])", file=out)
    records = []
    cases = [(problem, N) for problem in plan["problems"] for N in plan["sizes"]]
    cases += [(problem, N) for problem in plan["scenarios"] for N in plan["scenario_sizes"]]
    for problem, N in cases:
        if problem in SCENARIO_PROBLEMS:
            new = _bench_case(cfg, None, problem, N, plan, np)
        else:
            pcfg = Config.load(path.parent / cfg.table("bench").table("configs").string(problem))
            new = _bench_case(cfg, pcfg, problem, N, plan, np)
        records += new
        if not args.json:
            for r in new:
                print(_row(r), flush=True)
    if args.json:
        print(json.dumps(records, indent=1))
    else:
        for line in _checks(records):
            print(line)
        print(f"machine: {json.dumps(machine_info())}")
    return 0


def _bench_plan(cfg, quick: bool) -> dict:
    b = cfg.table("bench")
    q = b.table("quick", {}) if quick else None

    def pick(key, getter):
        return getter(q, key) if q is not None and key in q else getter(b, key)

    ints = lambda t, k: t.integer(k, min=1)  # noqa: E731
    lists = lambda t, k: list(t.get(k, type=list))  # noqa: E731
    qp_solvers = list(pick("qp_solvers", lists))
    if NEW_QP not in qp_solvers:   # the new back-end beside today's
        at = qp_solvers.index("hpipm") + 1 if "hpipm" in qp_solvers else len(qp_solvers)
        qp_solvers.insert(at, NEW_QP)
    return {"problems": pick("problems", lists), "sizes": [int(n) for n in pick("sizes", lists)],
            "qp_solvers": qp_solvers, "nlp_solvers": pick("nlp_solvers", lists),
            "warmup_steps": pick("warmup_steps", ints), "rti_steps": pick("rti_steps", ints),
            "nlp_steps": pick("nlp_steps", ints),
            "nlp_max_N": {k: int(v) for k, v in b.table("nlp_max_N", {}).to_dict().items()},
            "scenarios": list(SCENARIO_PROBLEMS),
            "scenario_sizes": list(SCENARIO_SIZES[:1] if quick else SCENARIO_SIZES)}


def _acados_plan(args) -> tuple[bool, str]:
    """(run acados' rows?, the one line saying which acados runs or why it is skipped)."""
    from robot_stack.mpc import acados_environment as acados

    if getattr(args, "no_acados", False):
        return False, "skipped (--no-acados)"
    if getattr(args, "quick", False) and not getattr(args, "acados", False):
        return False, "skipped with --quick (add --acados to run it)"
    reason = acados.unavailable_reason()
    if reason is not None:
        return False, f"skipped: {reason}"
    m = acados.read_manifest() or {}
    return True, (f"{acados.WHEEL_NAME} {m.get('version')} (its CasADi {m.get('casadi')}) in its own environment; "
                  "SQP-RTI with its defaults, rows 'rti-acados'")


def _new_qp_line() -> str:
    """Which HPIPM 'hpipm-ocp' runs here, or why it cannot (then its rows are skipped)."""
    from robot_stack.mpc.qp_backend import hpipm_ocp_library

    reason, lib = hpipm_ocp_library()
    return lib.describe() if lib is not None else f"unavailable ({reason}); its rows are skipped"


def _scenario(problem: str, pcfg, N: int, np):
    """(ocp, x0, parameters to set) of one benchmark problem at horizon N."""
    if problem == "load_object":
        from robot_stack.mpc.problems import load_object as lo
        ocp = lo.load_object_ocp(pcfg.with_overrides([f"ocp.N={N}"]))
        ref = np.zeros(6)
        ref[2] = 0.8
        k = lo.true_coefficients(pcfg, lo.load_error_model(pcfg))
        return ocp, np.array(pcfg.table("closed_loop").vector("x0", length=6)), {"x_ref": ref, "K": k}
    if problem == "quadrotor":
        from robot_stack.mpc.problems.quadrotor import quadrotor_ocp
        ocp = quadrotor_ocp(pcfg, N=N)
        sc = pcfg.table("scenario")
        return ocp, np.array(sc.vector("x0", length=12)), {"x_ref": np.array(sc.vector("x_ref", length=12))}
    if problem == "structured":
        from robot_stack.mpc.problems.structured import structured_ocp
        ocp = structured_ocp(pcfg, N=N)
        rng = np.random.default_rng(pcfg.table("size").integer("seed", min=0))
        return ocp, pcfg.table("scenario").positive("x0_scale") * rng.standard_normal(ocp.nx), {}
    raise ValueError(f"unknown benchmark problem {problem!r}; known: load_object, quadrotor, structured")


def _scenario_solver_table(problem: str) -> dict:
    """The [solver] table of a scenario's config (what its MPC runs with)."""
    from robot_stack.scenarios import scenario

    return scenario(problem).settings().solver.to_dict()


def _scenario_solver(cfg, problem: str, N: int, qp: str, np, configure=None):
    """(RTISolver, x0, build seconds) of a scenario's MPC at horizon N, solved to convergence at
    its start state (parameters set as the planner sets them, then held). `configure(options)`,
    if given, edits the SolverOptions last (e.g. tighter tolerances for a comparison)."""
    from robot_stack.codegen import CodegenOptions
    from robot_stack.mpc.solver_options import SolverOptions
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1.controllers import nominal_model
    from robot_stack.scenarios.b1_z1.planner import ObjectPlanner

    sc = scenario(problem)
    settings = sc.settings([f"ocp.N={N}"])
    obj = sc.object_type(settings, "run")
    q0 = obj.start_configuration()
    model, k0 = nominal_model(obj.input_names, obj.output_names)
    options = SolverOptions.from_config(settings.solver)
    options.qp_solver = qp
    options.codegen = CodegenOptions.from_config(cfg.table("solver").table("codegen", {}))
    if configure is not None:
        configure(options)
    t0 = time.perf_counter()
    planner = ObjectPlanner(obj, model, q0, options)
    build_s = time.perf_counter() - t0
    planner.warm_up_at_start(q0, np.asarray(k0, float))
    solver = planner.solver
    return solver, solver.w[solver.layout.x_index(0)].copy(), build_s


def _bench_case(cfg, pcfg, problem: str, N: int, plan: dict, np) -> list[dict]:
    from robot_stack.mpc.rti_solver import RTISolver
    from robot_stack.mpc.solver_options import SolverOptions

    is_scenario = problem in SCENARIO_PROBLEMS
    records = []
    nlp_solver_obj = None
    ocp = x0 = params = None
    loop = None   # (solver, initial iterate, x0 sequence, u0 sequence) of the closed loop acados replays
    if not is_scenario:
        ocp, x0, params = _scenario(problem, pcfg, N, np)
    for qp in plan["qp_solvers"]:
        if qp == NEW_QP and _new_qp_unavailable():
            continue
        if is_scenario:
            solver, x0, build_s = _scenario_solver(cfg, problem, N, qp, np)
            ocp = solver.ocp
        else:
            options = SolverOptions.from_config(cfg.table("solver"))
            options.qp_solver = qp
            t0 = time.perf_counter()
            solver = RTISolver(ocp, options)
            build_s = time.perf_counter() - t0
            for name, value in params.items():
                solver.set_parameter(name, value)
            solver.set_initial_guess(x0, _hover_guess(solver, np))
        base = {"problem": problem, "nx": ocp.nx, "nu": ocp.nu, "N": N}
        prep, fb, total, failures, qp_iters = [], [], [], 0, []
        x = x0.copy()
        w_start, xs, us = solver.w.copy(), [], []
        gc.disable()
        try:
            for i in range(plan["warmup_steps"] + plan["rti_steps"]):
                p_ms = solver.prepare()
                xs.append(x.copy())
                result = solver.feedback(x)
                us.append(result.u0)
                if i >= plan["warmup_steps"]:
                    prep.append(p_ms)
                    fb.append(result.feedback_ms)
                    total.append(p_ms + result.feedback_ms)
                    qp_iters.append(result.qp_iterations)
                    failures += not result.success
                x = _plant(solver, x, result.u0, np)
        finally:
            gc.enable()
        extra = {"ns": solver.layout.ns, "ng": solver.layout.ng, "failures": failures,
                 "qp_iterations_median": float(np.median(qp_iters)), "build_s": round(build_s, 3),
                 "compilations": solver.n_compilations, "qp_backend": solver.qp.solver,
                 "hpipm_mode": str(solver.options.hpipm.get("mode", "")) if "hpipm" in qp else ""}
        for phase, samples in (("preparation", prep), ("feedback", fb), ("total", total)):
            records.append({**base, "solver": f"rti-{qp}", "phase": phase, **_stats(samples, np), **extra})
        nlp_solver_obj = solver
        if loop is None or qp == NEW_QP:
            loop = (solver, w_start, np.array(xs), np.array(us))
    if plan.get("acados") and loop is not None:
        records += _acados_case(loop, base, plan, np)
    if not is_scenario and N <= plan["nlp_max_N"].get(problem, N) and nlp_solver_obj is not None:
        for nlp in plan["nlp_solvers"]:
            records.append({**base, "solver": nlp, "phase": "total",
                            **_nlp_loop(nlp_solver_obj, nlp, x0, plan["nlp_steps"], np)})
    return records


def _acados_case(loop, base: dict, plan: dict, np) -> list[dict]:
    """acados' RTI rows of one case: our closed loop's x0 sequence from the same start iterate."""
    from robot_stack.mpc import acados_comparison

    solver, w_start, xs, us = loop
    r = acados_comparison.rti_sequence(solver, xs, initial_w=w_start, warmup=plan["warmup_steps"],
                                       shift=solver.options.shift)
    u0 = np.asarray(r["u0"])[:, : solver.ocp.nu]
    extra = {"failures": int(sum(st != 0 for st in r["status"])),
             "qp_iterations_median": float(np.median(r["qp_iterations"])), "build_s": r["build_s"],
             "compilations": int(r["compiled"]), "qp_backend": r["options"]["qp_solver"],
             "hpipm_mode": str(r["options"].get("hpipm_mode") or ""), "acados_options": r["options"],
             "acados_internal_total_median_ms": round(float(np.median(r["internal_total_ms"])), 4),
             "u0_max_abs_diff": float(np.max(np.abs(u0 - us)))}
    return [{**base, "solver": ACADOS, "phase": phase, **_stats(r[f"{phase}_ms"], np), **extra}
            for phase in ("preparation", "feedback", "total")]


def _new_qp_unavailable() -> bool:
    from robot_stack.mpc.qp_backend import hpipm_ocp_library

    return hpipm_ocp_library()[1] is None


def _hover_guess(solver, np):
    """u_ref if the problem declares one (hover thrust), else zeros."""
    try:
        return solver.get_parameter("u_ref")[0]
    except KeyError:
        return np.zeros(solver.layout.nu)


def _plant(solver, x, u, np):
    """One interval of the OCP's own model (the benchmark plant)."""
    return np.asarray(solver.tr.F(x, u, solver.parameters[:, 0])).ravel()


def _nlp_loop(solver, nlp: str, x0, steps: int, np) -> dict:
    L = solver.layout
    solver.set_initial_guess(x0, _hover_guess(solver, np))
    guess = solver.w.copy()
    lam_g = None
    x = x0.copy()
    times, failures, iters = [], 0, []
    for _ in range(steps):
        plan, raw = solver.nlp_solve(nlp, x, initial_guess=guess, lam_g0=lam_g)
        times.append(plan.feedback_ms)
        iters.append(plan.sqp_iterations)
        failures += not plan.success
        X, U, S = L.split(np.asarray(raw["x"]).ravel())
        guess = L.join(np.vstack([X[1:], X[-1:]]), np.vstack([U[1:], U[-1:]]), np.vstack([S[1:], S[-1:]]))
        lam_g = np.asarray(raw["lam_g"]).ravel()
        x = _plant(solver, x, U[0], np)
    return {**_stats(times, np), "failures": failures, "iterations_median": float(np.median(iters))}


def _stats(samples, np) -> dict:
    a = np.asarray(samples, dtype=float)
    return {"median_ms": round(float(np.median(a)), 4), "p99_ms": round(float(np.percentile(a, 99)), 4),
            "samples": int(a.size)}


def _row(r: dict) -> str:
    return (f"{r['problem']:<12} nx {r['nx']:>3} nu {r['nu']:>3} N {r['N']:>3}  {r['solver']:<15} "
            f"{r['phase']:<12} median {r['median_ms']:>9.3f} ms  p99 {r['p99_ms']:>9.3f} ms"
            f"  (n={r['samples']}, failures {r.get('failures', 0)})")


def _checks(records: list[dict]) -> list[str]:
    """The issue's figures: linear growth in N, the 12-state system's times at N = 20."""
    def get(problem, solver, phase, N):
        for r in records:
            if (r["problem"], r["solver"], r["phase"], r["N"]) == (problem, solver, phase, N):
                return r["median_ms"]
        return None

    lines = []
    for problem in sorted({r["problem"] for r in records}):
        t20, t80 = get(problem, "rti-hpipm", "total", 20), get(problem, "rti-hpipm", "total", 80)
        if t20 and t80:
            lines.append(f"check {problem}: RTI total N=80 / N=20 = {t80 / t20:.2f} (want < 5)")
    fb, tot = get("quadrotor", "rti-hpipm", "feedback", 20), get("quadrotor", "rti-hpipm", "total", 20)
    if fb is not None and tot is not None:
        lines.append(f"check quadrotor N=20: feedback median {fb:.3f} ms (want < 1), "
                     f"RTI total median {tot:.3f} ms (want < 3)")
    for problem, N in sorted({(r["problem"], r["N"]) for r in records}):
        old, new = get(problem, "rti-hpipm", "feedback", N), get(problem, f"rti-{NEW_QP}", "feedback", N)
        if old and new:
            lines.append(f"{NEW_QP} {problem} N={N}: feedback median {new:.3f} ms vs hpipm {old:.3f} ms "
                         f"(ratio {new / old:.2f})")
    lines += _acados_lines(records, get)
    return lines


def _acados_lines(records: list[dict], get) -> list[str]:
    """Ours / acados per case: RTI total median and p99, our 'hpipm-ocp' rows (else 'hpipm')."""
    lines = []
    for problem, N in sorted({(r["problem"], r["N"]) for r in records if r["solver"] == ACADOS}):
        ours = next((qp for qp in (f"rti-{NEW_QP}", "rti-hpipm") if get(problem, qp, "total", N)), None)
        if ours is None:
            continue
        row = {(r["solver"], r["phase"]): r for r in records if (r["problem"], r["N"]) == (problem, N)}
        a, b = row[(ours, "total")], row[(ACADOS, "total")]
        pa, pb = row[(ours, "preparation")]["median_ms"], row[(ACADOS, "preparation")]["median_ms"]
        fa, fb = row[(ours, "feedback")]["median_ms"], row[(ACADOS, "feedback")]["median_ms"]
        lines.append(f"ours/acados {problem} N={N}: {ours} / rti-acados total median {a['median_ms']:.3f} / "
                     f"{b['median_ms']:.3f} ms = {a['median_ms'] / b['median_ms']:.2f}, p99 {a['p99_ms']:.3f} / "
                     f"{b['p99_ms']:.3f} ms = {a['p99_ms'] / b['p99_ms']:.2f} (preparation {pa / pb:.2f}, "
                     f"feedback {fa / fb:.2f}); max |u0 ours - u0 acados| {b['u0_max_abs_diff']:.1e}")
    return lines
