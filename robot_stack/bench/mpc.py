"""`robot-stack bench mpc`: RTI preparation / feedback times vs Ipopt and sqpmethod.

For each problem (the 1 kg load, a 12-state quadrotor, a 32-state / 33-input
problem of the quadruped manipulator's size) and horizon N, a closed loop runs on
the OCP's own discrete model: RTI with HPIPM and with proxsuite (timed per phase),
then CasADi's Ipopt and sqpmethod solving the same discretised NLP, each solve
warm-started from the previous one. Prints the machine, the configuration and a
table of median / p99 milliseconds; `--json` prints the records instead (the
machine and configuration then go to stderr). Compiled functions are cached, so
a rerun compiles nothing.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

DEFAULT_CONFIG = "mpc/bench.toml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, help=f"benchmark TOML (default configs/{DEFAULT_CONFIG})")
    parser.add_argument("--json", action="store_true", help="print the records as a JSON list")
    parser.add_argument("--quick", action="store_true", help="a smoke run: few sizes and steps")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set solver.codegen.codegen=false")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from robot_stack.machine import machine_info, machine_line
    from robot_stack.config import Config, repo_configs_dir

    path = Path(args.config) if args.config else repo_configs_dir() / DEFAULT_CONFIG
    cfg = Config.load(path)
    if args.set:
        cfg = cfg.with_overrides(args.set)
    plan = _bench_plan(cfg, args.quick)
    out = sys.stderr if args.json else sys.stdout
    print(machine_line(), file=out)
    print(f"config: {cfg.source}{' (--quick)' if args.quick else ''} | problems {plan['problems']} | "
          f"N {plan['sizes']} | RTI steps {plan['rti_steps']} (+{plan['warmup_steps']} warm-up) | "
          f"NLP solves {plan['nlp_steps']} | solver {cfg.table('solver').to_dict()}", file=out)
    records = []
    for problem in plan["problems"]:
        pcfg = Config.load(path.parent / cfg.table("bench").table("configs").string(problem))
        for N in plan["sizes"]:
            records += _bench_case(cfg, pcfg, problem, N, plan, np)
            if not args.json:
                for r in records:
                    if r["problem"] == problem and r["N"] == N:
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
    return {"problems": pick("problems", lists), "sizes": [int(n) for n in pick("sizes", lists)],
            "qp_solvers": pick("qp_solvers", lists), "nlp_solvers": pick("nlp_solvers", lists),
            "warmup_steps": pick("warmup_steps", ints), "rti_steps": pick("rti_steps", ints),
            "nlp_steps": pick("nlp_steps", ints),
            "nlp_max_N": {k: int(v) for k, v in b.table("nlp_max_N", {}).to_dict().items()}}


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


def _bench_case(cfg, pcfg, problem: str, N: int, plan: dict, np) -> list[dict]:
    from robot_stack.mpc.rti_solver import RTISolver
    from robot_stack.mpc.solver_options import SolverOptions

    ocp, x0, params = _scenario(problem, pcfg, N, np)
    records = []
    base = {"problem": problem, "nx": ocp.nx, "nu": ocp.nu, "N": N}
    nlp_solver_obj = None
    for qp in plan["qp_solvers"]:
        options = SolverOptions.from_config(cfg.table("solver"))
        options.qp_solver = qp
        t0 = time.perf_counter()
        solver = RTISolver(ocp, options)
        build_s = time.perf_counter() - t0
        for name, value in params.items():
            solver.set_parameter(name, value)
        prep, fb, total, failures, qp_iters = [], [], [], 0, []
        x = x0.copy()
        solver.set_initial_guess(x0, _hover_guess(solver, np))
        gc.disable()
        try:
            for i in range(plan["warmup_steps"] + plan["rti_steps"]):
                p_ms = solver.prepare()
                result = solver.feedback(x)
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
                 "compilations": solver.n_compilations}
        for phase, samples in (("preparation", prep), ("feedback", fb), ("total", total)):
            records.append({**base, "solver": f"rti-{qp}", "phase": phase, **_stats(samples, np), **extra})
        nlp_solver_obj = solver
    if N <= plan["nlp_max_N"].get(problem, N) and nlp_solver_obj is not None:
        for nlp in plan["nlp_solvers"]:
            records.append({**base, "solver": nlp, "phase": "total",
                            **_nlp_loop(nlp_solver_obj, nlp, x0, plan["nlp_steps"], np)})
    return records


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
    return (f"{r['problem']:<12} nx {r['nx']:>3} nu {r['nu']:>3} N {r['N']:>3}  {r['solver']:<11} "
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
    return lines
