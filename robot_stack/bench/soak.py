"""`robot-stack bench soak [--duration S] [--json]`: the door process set in real time for a long run.

One run of configs/launch/b1_z1_door.toml (plant, estimator, MPC, WBC, one process each) for
`--duration` seconds (default 1800), exactly `robot-stack launch CONFIG --mode realtime
--duration S --record R --set ...` in its own process, with the door's angle reference
repeated every `--reference-period-s` seconds (`[reference] period_s` of the door scenario,
passed to every scenario node as a params override: the door opens and closes over and over).

While it runs, this process reads the resident set size (VmRSS of /proc/<pid>/status) of the
launcher and of every node process every `--rss-period-s` seconds (10), from the set's start
(the launcher's READY line gives the pids and the common t0) to just before its end. Afterwards
the recording gives, per node and per minute (`--window-s`, 60 s of the wall-time timeline),
the compute time p50 / p99, the late ticks and each input's latency p50 / p99. The figures go
to <out>/soak.json beside the recording (and to stdout with --json); the exit code is 0 on a
pass, 1 on a fail.

Verdict: pass when every process's RSS at the end is less than 5 % above its RSS at the
first minute (the sample nearest to `--window-s`), no minute's compute p99 of any node is
twice the first minute's or more (per node), every minute has ticks, and the set ran to the
end (exit code 0). Deadline misses and the launch config's budgets are printed, not judged.
The first minute includes the start-up (the MPC's first ticks page in its generated code), so
its p99 is the baseline of the comparison as it is.

Run it with nothing else on the machine: another load changes the compute times minute by
minute, which this benchmark would report as drift.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

DEFAULT_CONFIG = Path("configs") / "launch" / "b1_z1_door.toml"
MAX_RSS_GROWTH = 0.05          # RSS at the end below (1 + this) x RSS at the first minute
MAX_P99_RATIO = 2.0            # a minute's compute p99 below this x the first minute's
END_MARGIN_S = 0.5             # the last RSS sample is taken this long before the set's end
STOP_GRACE_S = 30.0            # after SIGTERM on a timeout, SIGKILL this much later
OUTPUT_TAIL_LINES = 200        # lines of the launcher's output kept for an error message
LAUNCHER = "_launcher"         # the launcher process's name in the RSS table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=1800.0, help="seconds of real time (default 1800)")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), metavar="CONFIG",
                        help=f"launch TOML (default {DEFAULT_CONFIG})")
    parser.add_argument("--reference-period-s", type=float, default=8.0, metavar="S",
                        help="the door reference repeats every S seconds (default 8: closed 0.5 s, open "
                             "to 25.8 deg by 2.75 s, closed again by 8 s); 0: the scenario's own reference")
    parser.add_argument("--rss-period-s", type=float, default=10.0, metavar="S",
                        help="seconds between RSS samples of each process (default 10)")
    parser.add_argument("--window-s", type=float, default=60.0, metavar="S",
                        help="the 'minute' of the per-minute figures and of the RSS baseline (default 60)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a value of the launch config (repeatable), as `robot-stack launch --set`")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where the recording goes (default out/bench/soak/<UTC time>)")
    parser.add_argument("--timeout-s", type=float, default=900.0, metavar="S",
                        help="stop the set if it is not ready within S seconds or has not ended S seconds "
                             "after its duration (default 900)")
    parser.add_argument("--json", action="store_true", help="print one JSON object at the end")


# -- RSS ---------------------------------------------------------------------------------

def read_rss_kib(pid: int) -> int | None:
    """VmRSS of process `pid` in KiB (/proc/<pid>/status), None if it is gone or unreadable."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def sample_times(duration_s: float, period_s: float) -> list[float]:
    """Seconds after the set's t0 at which RSS is sampled: every period_s from 0 while before
    the end, and a last one END_MARGIN_S before the end."""
    last = max(0.0, duration_s - END_MARGIN_S)
    times = [k * period_s for k in range(int(math.floor(last / period_s)) + 1)]
    if last - times[-1] > 1e-9:
        times.append(last)
    return times


def rss_summary(samples: list[tuple[float, int | None]], window_s: float) -> dict:
    """From one process's (t s, RSS KiB or None) samples: the RSS at the first minute (the
    sample nearest to window_s), at the end (the last sample), and the growth (fraction) from
    the one to the other; None where no sample exists."""
    valid = [(t, v) for t, v in samples if v is not None]
    if not valid:
        return {"first_minute_t_s": None, "first_minute_kib": None, "end_t_s": None, "end_kib": None,
                "growth": None}
    t1, v1 = min(valid, key=lambda s: (abs(s[0] - window_s), s[0]))
    te, ve = valid[-1]
    return {"first_minute_t_s": t1, "first_minute_kib": v1, "end_t_s": te, "end_kib": ve,
            "growth": (ve - v1) / v1 if v1 > 0 else None}


# -- per-minute timing from the recording ------------------------------------------------------

def window_count(duration_s: float, window_s: float) -> int:
    """Whole windows in the run (at least 1); ticks after the last one count in it."""
    return max(1, int(math.floor(duration_s / window_s + 1e-9)))


def window_index(wall_s: np.ndarray, window_s: float, n_windows: int) -> np.ndarray:
    """The window (0-based) of each wall time (s since the set's start), clipped to the run's windows."""
    return np.clip(np.floor(np.asarray(wall_s, float) / window_s), 0, n_windows - 1).astype(int)


def _pct(v: np.ndarray, q: float) -> float | None:
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else None


def node_minutes(compute: dict[str, np.ndarray], miss: dict[str, np.ndarray] | None,
                 latencies: dict[str, dict[str, np.ndarray]], window_s: float, n_windows: int) -> list[dict]:
    """Per window of one node: ticks, compute p50 / p99 (ms), late ticks and each input's latency
    p50 / p99 (ms). Series are {value, wall_time} arrays as the recording reader gives them."""
    cw = window_index(compute.get("wall_time", np.zeros(0)), window_s, n_windows)
    cv = compute.get("value", np.zeros(0))
    if miss is not None and miss.get("value", np.zeros(0)).size:
        mw, mv = window_index(miss["wall_time"], window_s, n_windows), miss["value"]
    else:
        mw, mv = np.zeros(0, int), np.zeros(0)
    lat = {topic: (window_index(s.get("wall_time", np.zeros(0)), window_s, n_windows), s.get("value", np.zeros(0)))
           for topic, s in latencies.items()}
    out = []
    for k in range(n_windows):
        c = cv[cw == k]
        out.append({
            "minute": k + 1, "start_s": k * window_s, "ticks": int(c.size),
            "compute_p50_ms": _pct(c, 50), "compute_p99_ms": _pct(c, 99),
            "late_ticks": int(np.nansum(mv[mw == k])),
            "latency_ms": {topic: {"p50": _pct(v[w == k], 50), "p99": _pct(v[w == k], 99)}
                           for topic, (w, v) in lat.items()},
        })
    return out


def _timing_entity(entity: str) -> bool:
    """The launch's documents and the nodes' timing and inputs: not the nodes' own scalars."""
    return entity.startswith("/launch") or (entity.startswith("/nodes/") and "/scalars/" not in entity)


def read_timing(path: str | Path):
    """The parts of a recording the inspect report and the per-minute figures need (documents,
    text logs, /nodes/*/timing/* and /nodes/*/inputs/*), as an inspect_recording.RecordingData;
    the nodes' own scalars and the scene are skipped (a long run's file holds mostly those)."""
    from robot_stack.runtime.inspect_recording import read_recording

    return read_recording(path, keep=_timing_entity)


def minutes_from_recording(data, report: dict, window_s: float, n_windows: int) -> dict[str, list[dict]]:
    """node_minutes of every node of an inspect report, from its read recording."""
    out = {}
    for n in report["nodes"]:
        base = f"/nodes/{n['name']}"
        lat = {i["topic"]: data.scalars.get(f"{base}/inputs/{i['topic']}/latency_ms", {}) for i in n["inputs"]}
        out[n["name"]] = node_minutes(data.scalars.get(f"{base}/timing/compute_ms", {}),
                                      data.scalars.get(f"{base}/timing/deadline_miss"), lat, window_s, n_windows)
    return out


# -- verdict ------------------------------------------------------------------------------------

def verdict(rss: dict[str, dict], minutes: dict[str, list[dict]], exit_code: int | None,
            max_growth: float = MAX_RSS_GROWTH, max_ratio: float = MAX_P99_RATIO) -> dict:
    """Pass or fail with the reasons: each process's RSS growth (rss_summary) below max_growth,
    each node's minutes with ticks and a compute p99 below max_ratio x its first minute's, exit code 0."""
    failures = []
    if exit_code != 0:
        failures.append(f"the set did not run to the end (exit code {exit_code})")
    for name, r in rss.items():
        g = r.get("growth")
        if g is None:
            failures.append(f"{name}: no RSS at the first minute and the end")
        elif not g < max_growth:
            failures.append(f"{name}: RSS grew {100 * g:.1f} % (limit {100 * max_growth:g} %): "
                            f"{r['first_minute_kib'] / 1024:.1f} -> {r['end_kib'] / 1024:.1f} MiB")
    for node, rows in minutes.items():
        empty = [r["minute"] for r in rows if not r["ticks"]]
        if empty:
            failures.append(f"{node}: no ticks in minute(s) {', '.join(map(str, empty))}")
        first = rows[0]["compute_p99_ms"] if rows else None
        if first is None:
            continue
        for r in rows[1:]:
            p99 = r["compute_p99_ms"]
            if p99 is not None and not p99 < max_ratio * first:
                failures.append(f"{node}: minute {r['minute']} compute p99 {p99:.3f} ms >= {max_ratio:g} x the "
                                f"first minute's {first:.3f} ms")
    return {"pass": not failures, "failures": failures,
            "rule": f"RSS at the end < {1 + max_growth:g} x RSS at the first minute (every process); every "
                    f"minute's compute p99 < {max_ratio:g} x the first minute's (every node); exit code 0"}


# -- output -------------------------------------------------------------------------------------

def _f(v: float | None, fmt: str = ".3f") -> str:
    return "-" if v is None else format(v, fmt)


def format_rss(rss: dict[str, dict], window_s: float) -> list[str]:
    lines = [f"{'process':<20} {'pid':>8} {'RSS at %g s' % window_s:>14} {'RSS at end':>12} {'growth':>8}",]
    for name, r in rss.items():
        mib1 = None if r["first_minute_kib"] is None else r["first_minute_kib"] / 1024
        mibe = None if r["end_kib"] is None else r["end_kib"] / 1024
        g = None if r["growth"] is None else 100 * r["growth"]
        lines.append(f"{name:<20} {r.get('pid', 0):>8} {_f(mib1, '.1f'):>10} MiB {_f(mibe, '.1f'):>8} MiB "
                     f"{_f(g, '+.2f'):>7}%")
    return lines


def format_minutes(minutes: dict[str, list[dict]]) -> list[str]:
    """One row per minute, per node: compute p50 / p99 (ms) and late ticks."""
    nodes = list(minutes)
    head = f"{'minute':>6} | " + " | ".join(f"{n + ' p50/p99 ms late':<24}" for n in nodes)
    lines = [head, "-" * len(head)]
    for k in range(max((len(r) for r in minutes.values()), default=0)):
        cells = []
        for n in nodes:
            r = minutes[n][k]
            cells.append(f"{_f(r['compute_p50_ms']) + '/' + _f(r['compute_p99_ms']):<17} {r['late_ticks']:>6}")
        lines.append(f"{k + 1:>6} | " + " | ".join(f"{c:<24}" for c in cells))
    return lines


def format_latency(minutes: dict[str, list[dict]]) -> list[str]:
    """Per node and input: the range of the per-minute latency p99 (ms)."""
    lines = []
    for node, rows in minutes.items():
        topics = rows[0]["latency_ms"] if rows else {}
        for topic in topics:
            p99 = [r["latency_ms"][topic]["p99"] for r in rows if r["latency_ms"][topic]["p99"] is not None]
            if p99:
                lines.append(f"  {node:<10} input {topic:<22} latency p99 per minute {min(p99):.3f}-{max(p99):.3f} ms")
    return lines


# -- the run -----------------------------------------------------------------------------------

def scenario_overrides(config: str | Path, period_s: float) -> list[str]:
    """`--set` assignments giving every node of the launch config that names a scenario the
    override reference.period_s = period_s (none for 0)."""
    if not period_s > 0:
        return []
    with open(config, "rb") as f:
        nodes = tomllib.load(f).get("nodes", {})
    listed = json.dumps([f"reference.period_s={period_s:g}"])
    return [f"nodes.{name}.params.overrides={listed}" for name, n in nodes.items()
            if isinstance(n, dict) and "scenario" in (n.get("params") or {})]


def process_names(pids: dict[str, int]) -> dict[str, int]:
    """Process name (its nodes joined by '+') -> pid, from the READY line's node -> pid."""
    by_pid: dict[int, list[str]] = collections.defaultdict(list)
    for node, pid in pids.items():
        by_pid[int(pid)].append(node)
    return {"+".join(nodes): pid for pid, nodes in by_pid.items()}


def run_and_sample(cmd: list[str], duration_s: float, rss_period_s: float, timeout_s: float,
                   say=print) -> tuple[int | None, dict[str, int], dict[str, list[tuple[float, int | None]]], str]:
    """Run the launch command, sample every process's RSS on the schedule of sample_times from
    the set's t0; (exit code or None if killed on the timeout, process -> pid, process -> samples,
    the tail of the output)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    tail: collections.deque[str] = collections.deque(maxlen=OUTPUT_TAIL_LINES)
    ready: dict = {}
    ready_event = threading.Event()

    def pump() -> None:
        for line in proc.stdout:
            tail.append(line)
            if not ready_event.is_set() and "[launch] READY " in line:
                try:
                    ready.update(json.loads(line.split("[launch] READY ", 1)[1]))
                except json.JSONDecodeError:
                    pass
                ready_event.set()
        ready_event.set()   # the output ended (the launcher exited)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    pids: dict[str, int] = {}
    samples: dict[str, list[tuple[float, int | None]]] = {}
    timed_out = False
    try:
        if not ready_event.wait(timeout_s):
            timed_out = True
        elif ready:
            pids = {LAUNCHER: proc.pid, **process_names(ready["pids"])}
            samples = {name: [] for name in pids}
            t0 = float(ready["t0"])
            for ts in sample_times(duration_s, rss_period_s):
                delay = t0 + ts - time.monotonic()
                if delay > 0 and _wait_exit(proc, delay):
                    break
                for name, pid in pids.items():
                    samples[name].append((ts, read_rss_kib(pid)))
                say(f"t {ts:7.1f} s RSS " + "  ".join(
                    f"{n} {'-' if s[-1][1] is None else f'{s[-1][1] / 1024:.1f}'}" for n, s in samples.items())
                    + " MiB")
            wait_s = max(0.0, t0 + duration_s - time.monotonic()) + timeout_s
        else:
            wait_s = timeout_s
        if not timed_out:
            try:
                proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                timed_out = True
    finally:
        if proc.poll() is None:
            stop_group(proc)
        reader.join(timeout=5.0)
    return (None if timed_out else proc.returncode), pids, samples, "".join(tail)


def _wait_exit(proc: subprocess.Popen, seconds: float) -> bool:
    """Sleep up to `seconds`; True if the process exited meanwhile."""
    try:
        proc.wait(timeout=seconds)
        return True
    except subprocess.TimeoutExpired:
        return False


def stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM the launch's process group (the launcher stops its set), SIGKILL after STOP_GRACE_S
    (shared by the benches that start `robot-stack launch` in a process group of its own)."""
    for sig, grace in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace)
            return
        except subprocess.TimeoutExpired:
            continue


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_line
    from robot_stack.runtime.inspect_recording import inspect_recording

    def error(text: str) -> int:
        print(f"robot-stack bench soak: {text}", file=sys.stderr)
        return 2

    if not (args.window_s > 0 and args.rss_period_s > 0 and args.timeout_s > 0):
        return error("--window-s, --rss-period-s and --timeout-s must be > 0")
    if not args.duration >= 2 * args.window_s:
        return error(f"--duration must be at least two windows ({2 * args.window_s:g} s): the first is the baseline")
    if args.reference_period_s < 0:
        return error("--reference-period-s must be >= 0")
    if not Path(args.config).is_file():
        return error(f"no such config: {args.config}")
    out = Path(args.out or Path("out") / "bench" / "soak" / time.strftime("%Y%m%d-%H%M%S", time.gmtime()))
    out.mkdir(parents=True, exist_ok=True)
    rec = out / f"{Path(args.config).stem}_soak.rrd"
    sets = scenario_overrides(args.config, args.reference_period_s) + list(args.set)
    cmd = [sys.executable, "-m", "robot_stack", "launch", args.config, "--mode", "realtime",
           "--duration", str(args.duration), "--record", str(rec)]
    for s in sets:
        cmd += ["--set", s]
    machine = machine_line()
    reference = (f"door reference repeated every {args.reference_period_s:g} s" if args.reference_period_s > 0
                 else "the scenario's own door reference")
    print(f"bench soak: {args.config}, {args.duration:g} s real time, {reference}; RSS every {args.rss_period_s:g} s, "
          f"minutes of {args.window_s:g} s; recording {rec}", flush=True)
    print("config: robot-stack launch " + " ".join(cmd[4:]), flush=True)
    print(machine, flush=True)
    started = time.strftime("%H:%M:%S", time.gmtime())
    code, pids, samples, output = run_and_sample(cmd, args.duration, args.rss_period_s, args.timeout_s,
                                                 say=lambda s: print(s, flush=True))
    if not rec.is_file():
        print(f"{started} no recording (exit {code}):\n{output[-3000:]}", file=sys.stderr)
        return 1
    data = read_timing(rec)
    report = inspect_recording(rec, data)
    n_windows = window_count(args.duration, args.window_s)
    minutes = minutes_from_recording(data, report, args.window_s, n_windows)
    rss = {name: {"pid": pids[name], **rss_summary(s, args.window_s), "samples": s} for name, s in samples.items()}
    v = verdict(rss, minutes, code)
    print(f"RSS per process (the first minute: the sample nearest {args.window_s:g} s; the end: "
          f"{END_MARGIN_S:g} s before the set's end):")
    print("\n".join("  " + line for line in format_rss(rss, args.window_s)))
    print("compute per node per minute (p50/p99 ms, late ticks):")
    print("\n".join("  " + line for line in format_minutes(minutes)))
    print("\n".join(format_latency(minutes)))
    for n in report["nodes"]:
        print(f"  {n['name']:<10} whole run: {n['rate_hz']:.1f} Hz, compute p99 {n['compute_ms']['p99']:.3f} ms, "
              f"misses {n['deadline_misses']} ({n['late_ticks']} late + {n['skipped_ticks']} skipped, "
              f"{100 * n['deadline_miss_fraction']:.3f} %), budgets {'met' if n['budgets_met'] else 'MISSED'}")
    print(f"exit code {code}; the launch config's budgets met: {report['budgets_met']} (printed, not judged)")
    print(f"verdict: {'PASS' if v['pass'] else 'FAIL'} ({v['rule']})")
    for f in v["failures"]:
        print(f"  {f}")
    print(machine)
    result = {"config": args.config, "command": cmd[3:], "duration_s": args.duration,
              "reference_period_s": args.reference_period_s, "rss_period_s": args.rss_period_s,
              "window_s": args.window_s, "recording": str(rec), "start_utc": started,
              "exit_code": code, "machine": machine, "rss": rss, "minutes": minutes,
              "nodes": {n["name"]: {"rate_hz": n["rate_hz"], "compute_p99_ms": n["compute_ms"]["p99"],
                                    "misses": n["deadline_misses"], "late_ticks": n["late_ticks"],
                                    "skipped_ticks": n["skipped_ticks"],
                                    "miss_fraction": n["deadline_miss_fraction"],
                                    "budgets_met": n["budgets_met"]} for n in report["nodes"]},
              "budgets_met": report["budgets_met"], "verdict": v}
    print(f"result: {write_result(out, result)}")
    if args.json:
        print(json.dumps(result, default=float))
    return 0 if v["pass"] else 1


def write_result(out: Path, result: dict) -> Path:
    """The run's JSON (what --json prints) as <out>/soak.json, beside the recording."""
    path = Path(out) / "soak.json"
    path.write_text(json.dumps(result, default=float, indent=1) + "\n", encoding="utf-8")
    return path
