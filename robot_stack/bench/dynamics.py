"""`robot-stack bench dynamics`: code-generated CasADi dynamics vs Pinocchio.

For each robot (B1 + Z1 with a free-flyer; the ballbot-shaped chain of the
config): the SX Functions aba, crba and rnea of the CasADi transcription are
code-generated into one C file, compiled (`gcc -O2 -shared` by default, cached
under $ROBOT_STACK_CACHE/codegen) and loaded with casadi.external; each is then
called through `Function.buffer()` on preallocated numpy arrays, and Pinocchio's
`aba` / `crba` / `rnea` from Python on a preallocated Data. Reported per call:
median and p99 in microseconds (each call timed on its own with
perf_counter_ns; the timer's own median cost is printed), plus the SX build,
C generation and compile times, and the largest difference from Pinocchio (relative to max(1, |result|)).
With `bench.derivatives = true`, also `aba_derivatives` (compiled into its own
library) against Pinocchio's computeABADerivatives.
"""

from __future__ import annotations

from robot_stack.bench.timing_stats import duration_stats

import argparse
import json
import os
import time
from pathlib import Path

DEFAULT_CONFIG = "bench/dynamics.toml"
ROBOTS = ("b1_z1", "spherical_chain")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--config", default=None, help=f"TOML config (default: configs/{DEFAULT_CONFIG})")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set bench.calls=5000")
    parser.add_argument("--cpu", type=int, default=0, help="pin to this CPU (one core); -1 to not pin")


def _pin_cpu(cpu: int) -> None:
    if cpu >= 0 and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError:
            pass




def _codegen_options(settings: dict):
    from robot_stack.codegen import CodegenOptions

    return CodegenOptions(compiler=settings["compiler"], flags=tuple(settings["flags"]))


def _time_calls(call, calls: int, warmup: int) -> list[int]:
    clock = time.perf_counter_ns
    for _ in range(warmup):
        call()
    out = [0] * calls
    for i in range(calls):
        t0 = clock()
        call()
        out[i] = clock() - t0
    return out


def _buffered(f, inputs, outputs):
    """The zero-allocation call of a casadi.Function on fixed numpy arrays."""
    buf, call = f.buffer()
    for i, x in enumerate(inputs):
        buf.set_arg(i, memoryview(x))
    for i, y in enumerate(outputs):
        buf.set_res(i, memoryview(y))
    return buf, call


def _model(name: str, cfg):
    from robot_stack.models.casadi_reference_models import (
        SphericalChainParameters,
        b1_z1_model,
        spherical_chain_model,
    )

    if name == "b1_z1":
        return b1_z1_model()
    if name == "spherical_chain":
        return spherical_chain_model(SphericalChainParameters.from_config(cfg.table("spherical_chain")))
    raise ValueError(f"unknown robot '{name}' (known: {', '.join(ROBOTS)})")


def _random_state(model, rng):
    import numpy as np

    q = np.zeros(model.nq)
    for j in model.joints[1:]:
        s = slice(j.idx_q, j.idx_q + j.nq)
        if j.shortname() == "JointModelFreeFlyer":
            quat_xyzw = rng.standard_normal(4)
            q[s] = np.concatenate([rng.uniform(-1, 1, 3), quat_xyzw / np.linalg.norm(quat_xyzw)])
        else:
            q[s] = rng.uniform(-1, 1, j.nq)
    return q, rng.standard_normal(model.nv), rng.standard_normal(model.nv), rng.standard_normal(model.nv)


def bench_robot(name: str, cfg, settings: dict) -> tuple[dict, list[dict]]:
    """Build, compile and time one robot; (build record, timing records)."""
    import numpy as np
    import pinocchio as pin

    from robot_stack.codegen import compile_functions
    from robot_stack.models.casadi_robot import CasadiRobot

    model = _model(name, cfg)
    data = model.createData()
    t0 = time.perf_counter()
    robot = CasadiRobot(model)
    sx = {n: robot.function(n) for n in ("aba", "crba", "rnea")}
    build_s = time.perf_counter() - t0
    compiled = compile_functions(list(sx.values()), _codegen_options(settings), name=f"{name}_dynamics")
    q, v, a, tau = _random_state(model, np.random.default_rng(settings["seed"]))
    nv = model.nv
    # M comes out column-major in a flat buffer
    out = {"aba": np.zeros(nv), "crba": np.zeros(nv * nv), "rnea": np.zeros(nv)}
    args = {"aba": (q, v, tau), "crba": (q,), "rnea": (q, v, a)}
    reference = {
        "aba": lambda: pin.aba(model, data, q, v, tau),
        "crba": lambda: pin.crba(model, data, q),
        "rnea": lambda: pin.rnea(model, data, q, v, a),
    }
    records = []
    errors = {}
    keep = []  # keep buffers alive while their call objects are used
    for fname in ("aba", "crba", "rnea"):
        f = compiled.functions[fname]
        if not f.sparsity_out(0).is_dense():
            raise RuntimeError(f"{fname}: output is not dense; the buffer layout assumes it is")
        buf, call = _buffered(f, args[fname], [out[fname]])
        keep.append(buf)
        call()
        ref = np.array(reference[fname]())
        if fname == "crba":
            ref = np.triu(ref) + np.triu(ref, 1).T
        # relative to the result's magnitude (at least 1)
        errors[fname] = float(np.max(np.abs(out[fname].reshape(ref.shape, order="F") - ref))
                              / max(1.0, float(np.max(np.abs(ref)))))
        records.append({"robot": name, "function": fname, "impl": "casadi codegen",
                        **duration_stats(_time_calls(call, settings["calls"], settings["warmup"]))})
        records.append({"robot": name, "function": fname, "impl": "pinocchio (Python)",
                        **duration_stats(_time_calls(reference[fname], settings["calls"], settings["warmup"]))})
    if settings["vm_calls"] > 0:
        vm_out = np.zeros(nv)
        buf, call = _buffered(sx["aba"], args["aba"], [vm_out])
        keep.append(buf)
        records.append({"robot": name, "function": "aba", "impl": "casadi SX VM (uncompiled)",
                        **duration_stats(_time_calls(call, settings["vm_calls"],
                                                      min(settings["warmup"], settings["vm_calls"])))})
    n_instr = {n: int(f.n_instructions()) for n, f in sx.items()}
    build = {"robot": name, "nq": model.nq, "nv": nv, "sx_build_s": build_s,
             "codegen_s": compiled.codegen_seconds, "compile_s": compiled.compile_seconds,
             "cached": compiled.cached, "c_kib": compiled.c_bytes / 1024, "library": str(compiled.library),
             "sx_instructions": n_instr, "max_rel_error_vs_pinocchio": errors}
    if settings["derivatives"]:
        build["derivatives"], deriv_records = _bench_derivatives(name, model, robot, (q, v, tau), settings)
        records.extend(deriv_records)
    return build, records


def _bench_derivatives(name, model, robot, state, settings) -> tuple[dict, list[dict]]:
    """aba_derivatives (compiled, its own library) vs computeABADerivatives."""
    import numpy as np
    import pinocchio as pin

    from robot_stack.codegen import compile_functions

    q, v, tau = state
    data = model.createData()
    t0 = time.perf_counter()
    f_sx = robot.function("aba_derivatives")
    build_s = time.perf_counter() - t0
    compiled = compile_functions([f_sx], _codegen_options(settings), name=f"{name}_aba_derivatives")
    f = compiled.functions[f_sx.name()]
    nq, nv = model.nq, model.nv
    outs = [np.zeros(nv), np.zeros(nv * nq), np.zeros(nv * nv), np.zeros(nv * nv)]
    buf, call = _buffered(f, (q, v, tau), outs)
    call()
    pin.computeABADerivatives(model, data, q, v, tau)
    minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
    error = max(float(np.max(np.abs(outs[0] - data.ddq)) / max(1.0, float(np.max(np.abs(data.ddq))))),
                float(np.max(np.abs(outs[3].reshape(nv, nv, order="F") - minv)) / max(1.0, float(np.max(np.abs(minv))))))
    records = [
        {"robot": name, "function": "aba_derivatives", "impl": "casadi codegen",
         **duration_stats(_time_calls(call, settings["calls"], settings["warmup"]))},
        {"robot": name, "function": "aba_derivatives", "impl": "pinocchio (Python)",
         **duration_stats(_time_calls(lambda: pin.computeABADerivatives(model, data, q, v, tau),
                                       settings["calls"], settings["warmup"]))},
    ]
    del buf
    return {"sx_build_s": build_s, "sx_instructions": int(f_sx.n_instructions()),
            "codegen_s": compiled.codegen_seconds, "compile_s": compiled.compile_seconds,
            "cached": compiled.cached, "c_kib": compiled.c_bytes / 1024,
            "max_rel_error_vs_pinocchio (a, M^-1)": error}, records


def _timer_overhead_us(calls: int) -> float:
    import numpy as np

    samples = _time_calls(lambda: None, calls, 0)
    return float(np.median(np.asarray(samples)) / 1e3)


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_info, machine_line
    from robot_stack.config import Config, ConfigError, repo_configs_dir
    from robot_stack.codegen import CompilerNotFoundError, cache_root

    path = Path(args.config) if args.config else repo_configs_dir() / DEFAULT_CONFIG
    try:
        cfg = Config.load(path).with_overrides(args.set)
        bench = cfg.table("bench")
        flags = bench.get("flags", type=list)
        if not all(isinstance(x, str) for x in flags):
            raise ConfigError(f"{path}: bench.flags must be a list of strings")
        robots = bench.get("robots", type=list)
        unknown = [r for r in robots if r not in ROBOTS]
        if unknown:
            raise ConfigError(f"{path}: bench.robots: unknown robot(s) {unknown} (known: {', '.join(ROBOTS)})")
        settings = {
            "calls": bench.integer("calls", min=1), "warmup": bench.integer("warmup", min=0),
            "vm_calls": bench.integer("vm_calls", min=0), "compiler": bench.string("compiler"),
            "flags": tuple(flags), "seed": bench.integer("seed", min=0),
            "derivatives": bench.get("derivatives", type=bool),
        }
    except ConfigError as err:
        print(f"error: {err}")
        return 2
    _pin_cpu(args.cpu)
    builds, records = [], []
    try:
        for name in robots:
            build, recs = bench_robot(str(name), cfg, settings)
            builds.append(build)
            records.extend(recs)
    except CompilerNotFoundError as err:
        print(f"error: {err}")
        return 2
    timer_us = _timer_overhead_us(settings["calls"])
    if args.json:
        print(json.dumps({"benchmark": "dynamics", "config": str(path), "settings": {**settings, "flags": list(flags)},
                          "cpu": args.cpu, "timer_overhead_us": timer_us, "machine": machine_info(),
                          "builds": builds, "records": records}, indent=1))
        return 0
    print(f"robot-stack bench dynamics  ({path.name}; {settings['calls']} timed calls after {settings['warmup']} "
          f"warm-up; {settings['compiler']} {' '.join(flags)}; cache {cache_root()}; pinned to CPU {args.cpu})")
    print(machine_line())
    print(f"per-call timer overhead (median, included in the figures): {timer_us:.3f} us")
    print(f"{'robot':<16}{'function':<17}{'implementation':<28}{'median us':>10}{'p99 us':>10}")
    for r in records:
        print(f"{r['robot']:<16}{r['function']:<17}{r['impl']:<28}{r['median_us']:>10.2f}{r['p99_us']:>10.2f}")
    for b in builds:
        err = ", ".join(f"{k} {v:.1e}" for k, v in b["max_rel_error_vs_pinocchio"].items())
        instr = ", ".join(f"{k} {v}" for k, v in b["sx_instructions"].items())
        print(f"{b['robot']} (nq {b['nq']}, nv {b['nv']}): SX build {b['sx_build_s']:.2f} s "
              f"[instructions: {instr}]; C {b['c_kib']:.0f} KiB, codegen {b['codegen_s']:.2f} s, "
              f"compile {b['compile_s']:.2f} s{' (cached)' if b['cached'] else ''}; max |CasADi - Pinocchio| / max(1, |Pinocchio|): {err}")
        d = b.get("derivatives")
        if d:
            print(f"{b['robot']} aba_derivatives: SX build {d['sx_build_s']:.2f} s [{d['sx_instructions']} instructions]; "
                  f"C {d['c_kib']:.0f} KiB, codegen {d['codegen_s']:.2f} s, compile {d['compile_s']:.2f} s"
                  f"{' (cached)' if d['cached'] else ''}; max rel. error (a, M^-1) "
                  f"{d['max_rel_error_vs_pinocchio (a, M^-1)']:.1e}")
    return 0


if __name__ == "__main__":  # python -m robot_stack.bench.dynamics
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    raise SystemExit(run(parser.parse_args()))
