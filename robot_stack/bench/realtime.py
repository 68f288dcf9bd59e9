"""`robot-stack bench realtime CONFIG [CONFIG ...]`: how often a process set meets its budgets.

One real-time run proves little on a shared machine whose speed swings within minutes. This
benchmark runs each launch config `--runs` times, alternating between the configs, for
`--duration` seconds each. Each run is exactly `robot-stack launch CONFIG --duration S
--record R [--set ...]` in its own process, then `robot-stack inspect R`. It prints one line
per run: the time, the machine's reference work at the start of the run, the verdict, and
per node the rate, compute p99 and deadline misses. Misses are split into the first second
(start-up) and the rest. At the end, per config: in how many runs every budget was met,
and the ranges over those runs. The recordings stay in `--out`. Run it with nothing else on
the machine: a build or a test run on the other core distorts every figure.

Headroom is what survives a busy host: `--disturb` starts a reproducible disturbance beside
each run when the set starts (bench/host_disturbance.py, pattern in
configs/bench/host_disturbance.toml: SCHED_FIFO above every node, bursts on each CPU in turn
and a periodic long stall). Before and after each run the machine's own wake-up lateness is
measured (`bench jitter`, `--jitter-s` per CPU; 0: not measured). `--json` prints, per run,
the verdict, per node the rate, misses, compute p99, the tick's own CPU p50 / p99 and the
control-loop CPU p50 / p99, the whole
set's CPU (every thread of every process) and the jitter before and after.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

START_UP_S = 1.0   # misses before this (seconds of the run) are reported apart


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("configs", nargs="+", metavar="CONFIG", help="launch TOML files (run alternately)")
    parser.add_argument("--runs", type=int, default=5, help="runs of each config (default 5)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per run (default 10)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a value of every config (repeatable), as `robot-stack launch --set`")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where the recordings go (default out/bench/realtime/<UTC time>)")
    parser.add_argument("--disturb", nargs="?", const="default", default=None, metavar="PATTERN",
                        help="run a host disturbance beside each run (default pattern "
                             "configs/bench/host_disturbance.toml, or a TOML of the same form)")
    parser.add_argument("--jitter-s", type=float, default=1.0,
                        help="bench jitter seconds per CPU before and after each run (default 1; 0: none)")
    parser.add_argument("--json", action="store_true", help="print one JSON object at the end")


def run_summary(report: dict, misses_at_start: dict[str, int]) -> dict:
    """The figures of one run from its inspect report and each node's misses in the first second."""
    def loop_cpu(n: dict) -> dict | None:
        loop = n.get("loop_cpu_ms")
        return None if not loop else {"p50_ms": loop["p50"], "p99_ms": loop["p99"], "core_share": loop["core_share"]}

    return {
        "budgets_met": bool(report["budgets_met"]),
        "reference_work_us": (report.get("machine") or {}).get("reference_work_us"),
        "set_cpu_cores": (report.get("set_cpu") or {}).get("cores"),
        "set_cpu_cores_by_process": (report.get("set_cpu") or {}).get("cores_by_process"),
        "nodes": {n["name"]: {"rate_hz": n["rate_hz"], "compute_p99_ms": n["compute_ms"]["p99"],
                              "compute_p50_ms": n["compute_ms"]["p50"],
                              "tick_cpu": (None if not n.get("cpu_ms") else
                                           {"p50_ms": n["cpu_ms"]["p50"], "p99_ms": n["cpu_ms"]["p99"]}),
                              "miss_fraction": n["deadline_miss_fraction"], "misses": int(n["deadline_misses"]),
                              "misses_at_start": int(misses_at_start.get(n["name"], 0)),
                              "loop_cpu": loop_cpu(n)}
                  for n in report["nodes"]},
    }


def misses_in_first_second(data) -> dict[str, int]:
    """Late ticks per node with sim_time < START_UP_S, from a read recording (RecordingData)."""
    out = {}
    for path, series in data.scalars.items():
        if path.startswith("/nodes/") and path.endswith("/timing/deadline_miss"):
            t, v = series.get("sim_time", np.zeros(0)), series["value"]
            out[path.split("/")[2]] = int(np.nansum(v[t < START_UP_S])) if t.size == v.size else 0
    return out


def format_run(summary: dict) -> str:
    parts = [f"{name} {n['rate_hz']:.1f} Hz p99 {n['compute_p99_ms']:.2f} ms {100 * n['miss_fraction']:.2f} % "
             f"({n['misses_at_start']}+{n['misses'] - n['misses_at_start']})" for name, n in summary["nodes"].items()]
    cores = summary.get("set_cpu_cores")
    return (f"met {summary['budgets_met']!s:5} | " + " | ".join(parts)
            + (f" | set {cores:.2f} cores" if cores is not None else ""))


def config_summary(runs: list[dict]) -> dict:
    """Over the runs of one config: how many met every budget, and per node the ranges over those."""
    met = [r for r in runs if r["budgets_met"]]
    nodes = {}
    for name in (runs[0]["nodes"] if runs else {}):
        vals = [r["nodes"][name] for r in met if name in r["nodes"]]
        if vals:
            nodes[name] = {"rate_hz_min": min(v["rate_hz"] for v in vals),
                           "compute_p99_ms": [min(v["compute_p99_ms"] for v in vals), max(v["compute_p99_ms"] for v in vals)],
                           "miss_fraction_max": max(v["miss_fraction"] for v in vals)}
    return {"runs": len(runs), "met": len(met), "nodes_in_met_runs": nodes}


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_line
    from robot_stack.runtime.inspect_recording import inspect_recording, read_recording

    if args.runs < 1 or not args.duration > 0:
        print("robot-stack bench realtime: --runs must be >= 1 and --duration > 0", file=sys.stderr)
        return 2
    missing = [c for c in args.configs if not Path(c).is_file()]
    if missing:
        print(f"robot-stack bench realtime: no such config: {', '.join(missing)}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("out") / "bench" / "realtime" / time.strftime("%Y%m%d-%H%M%S", time.gmtime()))
    out.mkdir(parents=True, exist_ok=True)
    pattern_path, pattern = None, None
    if args.disturb is not None:
        from robot_stack.bench.host_disturbance import DEFAULT_CONFIG, DisturbancePattern

        pattern_path = DEFAULT_CONFIG if args.disturb == "default" else Path(args.disturb)
        pattern = DisturbancePattern.load(pattern_path)
    print(f"bench realtime: {len(args.configs)} config(s) x {args.runs} runs x {args.duration:g} s, alternating; "
          f"recordings in {out}", flush=True)
    if pattern is not None:
        print(f"host disturbance beside each run: {pattern.describe()} ({pattern_path})", flush=True)
    print(machine_line(), flush=True)
    results: dict[str, list[dict]] = {c: [] for c in args.configs}
    for i in range(args.runs):
        for config in args.configs:
            name = Path(config).stem
            rec = out / f"{name}_{i:02d}.rrd"
            cmd = [sys.executable, "-m", "robot_stack", "launch", config, "--mode", "realtime",
                   "--duration", str(args.duration), "--record", str(rec)]
            for s in args.set:
                cmd += ["--set", s]
            jitter_before = machine_jitter(args.jitter_s)
            started = time.strftime("%H:%M:%S", time.gmtime())
            code, output = launch_run(cmd, pattern_path, args.duration)
            jitter_after = machine_jitter(args.jitter_s)
            if not rec.is_file():
                print(f"{started} {name} run {i}: no recording (exit {code}):\n{output[-2000:]}", file=sys.stderr)
                return 1
            data = read_recording(rec)
            summary = run_summary(inspect_recording(rec, data), misses_in_first_second(data))
            summary.update({"config": config, "run": i, "start_utc": started, "recording": str(rec),
                            "exit_code": code, "disturbance": None if pattern is None else pattern.to_dict(),
                            "jitter_before": jitter_before, "jitter_after": jitter_after})
            results[config].append(summary)
            print(f"{started} {name} run {i} ref {summary['reference_work_us']} us  {format_run(summary)}"
                  + format_jitter(jitter_before, jitter_after), flush=True)
    print("summary (misses: first second + rest; ranges over the runs that met every budget):")
    summaries = {c: config_summary(r) for c, r in results.items()}
    for config, s in summaries.items():
        ranges = "; ".join(f"{n} >= {v['rate_hz_min']:.1f} Hz, compute p99 {v['compute_p99_ms'][0]:.2f}-"
                           f"{v['compute_p99_ms'][1]:.2f} ms, misses <= {100 * v['miss_fraction_max']:.2f} %"
                           for n, v in s["nodes_in_met_runs"].items())
        print(f"  {config}: budgets met in {s['met']} of {s['runs']} runs" + (f" ({ranges})" if ranges else ""))
    if args.json:
        print(json.dumps({"runs": results, "summary": summaries, "machine": machine_line(),
                          "disturbance": None if pattern is None else pattern.to_dict()}, default=float))
    return 0


def launch_run(cmd: list[str], pattern_path: Path | None, duration_s: float) -> tuple[int, str]:
    """Run one `robot-stack launch`; with a disturbance pattern, start it beside the set as soon as
    the launcher says READY (so it disturbs the run, not the start-up). (exit code, output)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    disturber = None
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if pattern_path is not None and disturber is None and "[launch] READY" in line:
                from robot_stack.bench.host_disturbance import start

                disturber = start(pattern_path, duration_s)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if disturber is not None:
            try:
                disturber.wait(timeout=duration_s + 5.0)
            except subprocess.TimeoutExpired:
                disturber.kill()
                disturber.wait()
    return proc.returncode, "".join(lines)


def machine_jitter(seconds_per_cpu: float) -> dict | None:
    """`bench jitter` at 1 kHz on every CPU (its default loop), seconds_per_cpu each; None if 0."""
    if not seconds_per_cpu > 0:
        return None
    proc = subprocess.run([sys.executable, "-m", "robot_stack", "bench", "jitter", "--duration", str(seconds_per_cpu),
                           "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr[-500:]}
    rows = json.loads(proc.stdout)["cpus"]
    return {str(r["cpu"]): {"late_percent": r["late_percent"], "p99_ms": r["p99_ms"], "max_ms": r["max_ms"]}
            for r in rows}


def format_jitter(before: dict | None, after: dict | None) -> str:
    def one(j: dict | None) -> str:
        if not j or "error" in j:
            return "-"
        return "/".join(f"{v['late_percent']:.1f}%" for v in j.values())
    return "" if before is None and after is None else f" | jitter late {one(before)} -> {one(after)}"
