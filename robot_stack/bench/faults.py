"""`robot-stack bench faults [--json] [--config PATH] [--only ROW]`: what the door set does when a node is lost.

Each row is its own bounded real-time run of the launch config (default
configs/launch/b1_z1_door.toml: plant, estimator, MPC, WBC, one process each) for
`--duration` s (10), exactly `robot-stack launch CONFIG --mode realtime --duration S --record R`
in its own process. `--fault-at` s (4) after the set's start (the common t0 of the launcher's
READY line, which also gives each node's pid) this process sends the row's signal to the
node's process with os.kill: SIGKILL, or SIGSTOP and SIGCONT `--stop-s` (0.2) s later.

From the recording (and the fault's time on the same monotonic clock):

- detect: the launcher's failure event for the node ("noticed at monotonic T") minus the
  fault time; "-" when the launcher declared nothing (a stop shorter than the config's
  heartbeat_timeout_s is not a hang);
- fallback: the first tick of the dependant in its fallback minus the fault time: the plant's
  `hold_active` (WBC lost), the WBC's `estimate_hold_active` (estimator lost) or an increment
  of its `fallback_ticks` (MPC lost); a tick's time is its wake-up (t0 + its wall_s);
- base drop: the largest drop of the plant's true base height (scalar base_z) below its value
  at the fault time over the rest of the run [cm]; for a stop, until `--settle-s` (1) after
  SIGCONT: the set then follows its plan again, and the door plan itself moves the base by
  up to 5 cm (at 1-3 s and 8-9 s of the door reference);
- fell: base_z below FALL_BASE_Z_M, or a robot geom other than a foot on the floor (the
  plant's `body_contact`);
- plant hold: the first tick of the plant's hold after the fault (within the base drop's
  window), for every row: the drivers' hold follows any loss of the WBC's torques;
- rows lost: per surviving node, the ticks it counted (its final counters) minus the telemetry
  rows recorded (a node stopped by the fault keeps its rows; a killed one has no final counters
  and is not counted).

Pass, per row: the expected end (the set stops when the plant is lost, else it runs to the
end); detect <= 100 ms when the launcher declares the failure (every kill); the fallback no
later than 2 periods of the dependant after the detection, or, when nothing is declared, than
the dependant's own staleness bound (its input's max_age_s, or the plant's hold delay) plus 2
periods after the fault; base drop <= 2 cm (<= 5 cm when the WBC is lost); no fall; no
telemetry rows lost by the survivors. Exit code 0 when every row passes, 1 otherwise.

Run it with nothing else on the machine: a busy host delays the chain, and a late tick can
look like a fallback that came late.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_CONFIG = Path("configs") / "launch" / "b1_z1_door.toml"
DETECT_LIMIT_S = 0.1          # the launcher notices a lost node within this
FALLBACK_PERIODS = 2          # a dependant is in its fallback this many of its periods after the detection
DROP_LIMIT_M = 0.02           # base height drop allowed ...
DROP_LIMIT_WBC_LOST_M = 0.05  # ... and when the WBC is lost
FALL_BASE_Z_M = 0.30          # a base lower than this has fallen (the B1 stands at ~0.52 m)
STOP_GRACE_S = 30.0
OUTPUT_TAIL_LINES = 200


@dataclass(frozen=True)
class Fault:
    name: str
    node: str
    how: str                    # "kill" | "stop"
    expected: str
    dependant: str | None       # the node whose fallback is timed
    signal_scalar: str | None   # its scalar that shows the fallback
    increment: bool = False     # the fallback shows as an increment (a counter), not as 1


def faults() -> list[Fault]:
    """The rows, in order."""
    rows = []
    for how in ("kill", "stop"):
        what = "SIGKILL" if how == "kill" else "SIGSTOP, SIGCONT"
        set_end = "the set continues" if how == "kill" else "the node resumes"
        rows += [
            Fault(f"{how}-estimator", "estimator", how,
                  f"{what}: {set_end}; the WBC on the last estimate for 50 ms, then the plant's drivers hold",
                  "wbc", "estimate_hold_active"),
            Fault(f"{how}-mpc", "mpc", how, f"{what}: {set_end}; WBC posture hold (no fresh plan)",
                  "wbc", "fallback_ticks", increment=True),
            Fault(f"{how}-wbc", "wbc", how, f"{what}: {set_end}; the plant's joint drivers hold",
                  "plant", "hold_active"),
        ]
    rows.insert(3, Fault("kill-plant", "plant", "kill", "SIGKILL: the set stops", None, None))
    rows.append(Fault("stop-plant", "plant", "stop", "SIGSTOP, SIGCONT: the plant resumes (the robot's time stops with it)",
                      None, None))
    return rows


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), metavar="PATH",
                        help=f"launch TOML with nodes plant, estimator, mpc, wbc (default {DEFAULT_CONFIG})")
    parser.add_argument("--only", action="append", default=[], metavar="ROW",
                        help="run only this row (repeatable): " + ", ".join(f.name for f in faults()))
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of real time per row (default 10)")
    parser.add_argument("--fault-at", type=float, default=4.0, metavar="S",
                        help="the fault this long after the set's start (default 4)")
    parser.add_argument("--stop-s", type=float, default=0.2, metavar="S",
                        help="SIGCONT this long after SIGSTOP (default 0.2)")
    parser.add_argument("--settle-s", type=float, default=1.0, metavar="S",
                        help="a stop's base drop is taken until this long after SIGCONT (default 1)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where the recordings go (default out/bench/faults/<UTC time>)")
    parser.add_argument("--timeout-s", type=float, default=600.0, metavar="S",
                        help="stop a row's set if it is not ready within S seconds or has not ended S seconds "
                             "after its duration (default 600)")
    parser.add_argument("--json", action="store_true", help="print one JSON object at the end")


# -- the run of one row ------------------------------------------------------------------------

def run_with_fault(cmd: list[str], fault: Fault, duration_s: float, fault_at_s: float, stop_s: float,
                   timeout_s: float) -> dict:
    """Run the launch command, send the fault at t0 + fault_at_s to the node's process; the
    exit code (None if killed on the timeout), the READY line's contents, the fault's (and
    SIGCONT's) monotonic times and the output's tail."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    tail: list[str] = []
    ready: dict = {}
    ready_event = threading.Event()

    def pump() -> None:
        for line in proc.stdout:
            tail.append(line)
            del tail[:-OUTPUT_TAIL_LINES]
            if not ready_event.is_set() and "[launch] READY " in line:
                try:
                    ready.update(json.loads(line.split("[launch] READY ", 1)[1]))
                except json.JSONDecodeError:
                    pass
                ready_event.set()
        ready_event.set()

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    out: dict = {"exit_code": None, "ready": ready, "fault_monotonic": None, "cont_monotonic": None}
    try:
        if ready_event.wait(timeout_s) and ready:
            pid = int(ready["pids"][fault.node])
            t_fault = float(ready["t0"]) + fault_at_s
            while (left := t_fault - time.monotonic()) > 0:
                time.sleep(min(left, 0.05) if left > 0.002 else 0.0)
            sig = signal.SIGKILL if fault.how == "kill" else signal.SIGSTOP
            out["fault_monotonic"] = time.monotonic()
            os.kill(pid, sig)
            if fault.how == "stop":
                time.sleep(stop_s)
                out["cont_monotonic"] = time.monotonic()
                os.kill(pid, signal.SIGCONT)
            try:
                out["exit_code"] = proc.wait(timeout=max(0.0, float(ready["t0"]) + duration_s - time.monotonic())
                                             + timeout_s)
            except subprocess.TimeoutExpired:
                pass
    finally:
        if proc.poll() is None:
            _stop_group(proc)
        reader.join(timeout=5.0)
    out["output"] = "".join(tail)
    return out


def _stop_group(proc: subprocess.Popen) -> None:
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


# -- the figures of one row from its recording --------------------------------------------------

_SCALARS = ("base_z", "body_contact", "hold_active", "estimate_hold_active", "fallback_ticks")


def _keep(entity: str) -> bool:
    return (entity.startswith("/launch") or entity.endswith("/summary") or entity.endswith("/info")
            or entity.endswith("/timing/compute_ms") or entity.endswith("/errors")
            or any(entity.endswith(f"/scalars/{s}") for s in _SCALARS))


def detection_time(events: list[tuple[str, str]], node: str) -> float | None:
    """The monotonic time at which the launcher noticed `node`'s failure (its first ERROR event
    "node NODE (pid P) failed: ...; noticed at monotonic T; ..."), None if none."""
    pattern = re.compile(rf"^node {re.escape(node)} \(pid \d+\) failed: .*?noticed at monotonic ([0-9.]+)")
    for level, text in events:
        m = pattern.match(text)
        if level == "ERROR" and m:
            return float(m.group(1))
    return None


def fallback_time(series: dict[str, np.ndarray] | None, t_fault_s: float, increment: bool) -> float | None:
    """Wall time [s since t0] of the first tick after t_fault_s (wall time) with the scalar at 1
    (or above its value at the fault, for a counter); None if none."""
    if not series or not series.get("value", np.zeros(0)).size:
        return None
    wall, value = series["wall_time"], series["value"]
    after = wall > t_fault_s
    if increment:
        before = value[~after]
        base = before[-1] if before.size else 0.0
        hit = after & (value > base)
    else:
        hit = after & (value >= 0.5)
    idx = np.flatnonzero(hit)
    return float(wall[idx[0]]) if idx.size else None


def base_drop(series: dict[str, np.ndarray] | None, t_fault_s: float,
              t_end_s: float = math.inf) -> tuple[float | None, float | None]:
    """(the largest drop [m] of base_z below its value at t_fault_s from then to t_end_s (wall
    times, s), its lowest value there [m]); None where there is no sample."""
    if not series or not series.get("value", np.zeros(0)).size:
        return None, None
    wall, z = series["wall_time"], series["value"]
    before, after = z[wall <= t_fault_s], z[(wall > t_fault_s) & (wall <= t_end_s)]
    if not before.size or not after.size:
        return None, None
    low = float(np.nanmin(after))
    return max(0.0, float(before[-1]) - low), low


def rows_lost(data, node: str) -> int | None:
    """Ticks `node` counted (its final counters) minus its telemetry rows; None without counters."""
    summary = json.loads(data.documents.get(f"/nodes/{node}/summary", "{}"))
    if "ticks" not in summary:
        return None
    rows = data.scalars.get(f"/nodes/{node}/timing/compute_ms", {}).get("value", np.zeros(0)).size
    return int(summary["ticks"]) - int(rows)


def staleness_bound_s(spec: dict, fault: Fault) -> float:
    """How long after its source stops the dependant may take to notice by itself: the plant's
    hold delay, or max_age_s of the dependant's input from the lost node."""
    dep = next(n for n in spec["nodes"] if n["name"] == fault.dependant)
    lost = next(n for n in spec["nodes"] if n["name"] == fault.node)
    if fault.dependant == "plant":
        p = dep["params"]
        return int(p.get("hold_after_periods", 2)) * float(p.get("command_period_s", 1.0 / 400.0)) + 1.0 / dep["rate_hz"]
    topics = set(lost["outputs"].values())
    return max(i["max_age_s"] for i in dep["inputs"].values() if i["topic"] in topics)


def evaluate(fault: Fault, run: dict, data, spec: dict, settle_s: float = 1.0) -> dict:
    """The row's figures and verdict (see the module docstring)."""
    t0 = float(run["ready"]["t0"])
    t_fault = run["fault_monotonic"]
    tf = t_fault - t0                       # the fault on the recording's wall timeline
    t_end = math.inf if run.get("cont_monotonic") is None else run["cont_monotonic"] - t0 + settle_s
    events = data.logs.get("/launch/events", [])
    noticed = detection_time(events, fault.node)
    detect = None if noticed is None else noticed - t_fault
    plant = "/nodes/plant/scalars"
    drop, low = base_drop(data.scalars.get(f"{plant}/base_z"), tf, t_end)
    contact = data.scalars.get(f"{plant}/body_contact", {})
    touched = bool(np.any(contact.get("value", np.zeros(0))[contact.get("wall_time", np.zeros(0)) > tf] > 0.5)) \
        if contact else False
    fell = None if low is None else bool(low < FALL_BASE_Z_M or touched)
    fallback = period = None
    if fault.dependant:
        series = data.scalars.get(f"/nodes/{fault.dependant}/scalars/{fault.signal_scalar}")
        hit = fallback_time(series, tf, fault.increment)
        fallback = None if hit is None else hit - tf
        period = 1.0 / next(n["rate_hz"] for n in spec["nodes"] if n["name"] == fault.dependant)
    plant_hold = fallback_time(data.scalars.get(f"{plant}/hold_active"), tf, False)
    if plant_hold is not None and plant_hold > t_end:
        plant_hold = None   # (a stop's row: a hold after the set settled again is not this fault's)
    survivors = [n["name"] for n in spec["nodes"] if not (fault.how == "kill" and n["name"] == fault.node)]
    lost = {n: rows_lost(data, n) for n in survivors}
    stopped = any(level == "ERROR" and "stopping the set" in text for level, text in events)
    failures = []
    if fault.node == "plant" and fault.how == "kill":
        if not stopped:
            failures.append("the set did not stop")
    else:
        if stopped or run["exit_code"] is None:
            failures.append("the set did not run to the end")
        if fault.how == "stop" and noticed is not None:
            failures.append("the stopped node was declared failed")
        if fault.how == "stop" and run["exit_code"] not in (0, None):
            failures.append(f"exit code {run['exit_code']}")
    if fault.how == "kill":
        if detect is None:
            failures.append("no detection")
        elif detect > DETECT_LIMIT_S:
            failures.append(f"detection {1e3 * detect:.1f} ms > {1e3 * DETECT_LIMIT_S:.0f} ms")
    if fault.dependant:
        if detect is not None:
            limit, since = detect + FALLBACK_PERIODS * period, "detection"
        else:
            limit, since = staleness_bound_s(spec, fault) + FALLBACK_PERIODS * period, "fault (undetected)"
        if fallback is None:
            failures.append(f"{fault.dependant}: no fallback")
        elif fallback > limit + 1e-9:
            failures.append(f"{fault.dependant} fallback at {1e3 * fallback:.1f} ms > {1e3 * limit:.1f} ms "
                            f"({since} + {FALLBACK_PERIODS} periods)")
    if fault.node != "plant":
        limit = DROP_LIMIT_WBC_LOST_M if fault.node == "wbc" else DROP_LIMIT_M
        if drop is None:
            failures.append("no base height after the fault")
        elif drop > limit:
            failures.append(f"base drop {100 * drop:.1f} cm > {100 * limit:.0f} cm")
        if fell:
            failures.append("fell")
    for n, k in lost.items():
        if k:
            failures.append(f"{n}: {k} telemetry rows lost")
    return {"fault": fault.name, "node": fault.node, "signal": fault.how, "expected": fault.expected,
            "exit_code": run["exit_code"], "set_stopped": stopped,
            "detect_ms": None if detect is None else 1e3 * detect,
            "fallback_node": fault.dependant, "fallback_signal": fault.signal_scalar,
            "fallback_ms": None if fallback is None else 1e3 * fallback,
            "fallback_after_detect_periods": (None if fallback is None or detect is None
                                              else (fallback - detect) / period),
            "plant_hold_ms": None if plant_hold is None else 1e3 * (plant_hold - tf),
            "base_drop_cm": None if drop is None else 100 * drop, "base_z_min_m": low, "fell": fell,
            "rows_lost": lost, "pass": not failures, "failures": failures}


# -- output -----------------------------------------------------------------------------------

def _f(v, fmt: str = ".1f") -> str:
    return "-" if v is None else format(v, fmt)


def format_table(rows: list[dict]) -> list[str]:
    head = (f"{'fault':<15} {'detect ms':>9} {'fallback ms':>16} {'plant hold ms':>13} {'drop cm':>8} "
            f"{'fell':>5} {'rows lost':>10}  verdict")
    lines = [head, "-" * len(head)]
    for r in rows:
        fb = "-" if r["fallback_node"] is None else f"{r['fallback_node']} {_f(r['fallback_ms'])}"
        lost = sum(v for v in r["rows_lost"].values() if v) if r["rows_lost"] else 0
        fell = "-" if r["fell"] is None else ("yes" if r["fell"] else "no")
        lines.append(f"{r['fault']:<15} {_f(r['detect_ms']):>9} {fb:>16} {_f(r['plant_hold_ms']):>13} "
                     f"{_f(r['base_drop_cm'], '.2f'):>8} {fell:>5} {lost:>10}  {'PASS' if r['pass'] else 'FAIL'}")
        lines.append(f"    expected: {r['expected']}")
        for f in r["failures"]:
            lines.append(f"    {f}")
    return lines


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_line
    from robot_stack.runtime.inspect_recording import read_recording

    def error(text: str) -> int:
        print(f"robot-stack bench faults: {text}", file=sys.stderr)
        return 2

    rows = faults()
    names = [f.name for f in rows]
    unknown = [o for o in args.only if o not in names]
    if unknown:
        return error(f"unknown row(s) {unknown}; rows: {', '.join(names)}")
    if args.only:
        rows = [f for f in rows if f.name in args.only]
    if not Path(args.config).is_file():
        return error(f"no such config: {args.config}")
    if not (0 < args.fault_at and args.fault_at + args.stop_s < args.duration and args.stop_s > 0
            and args.settle_s >= 0):
        return error("need 0 < --fault-at, --fault-at + --stop-s < --duration, --stop-s > 0, --settle-s >= 0")
    with open(args.config, "rb") as f:
        missing = {"plant", "estimator", "mpc", "wbc"} - set(tomllib.load(f).get("nodes", {}))
    if missing:
        return error(f"{args.config} lacks nodes {sorted(missing)}")
    out = Path(args.out or Path("out") / "bench" / "faults" / time.strftime("%Y%m%d-%H%M%S", time.gmtime()))
    out.mkdir(parents=True, exist_ok=True)
    machine = machine_line()
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else (lambda s: print(s, flush=True))
    say(f"bench faults: {args.config}, {args.duration:g} s real time per row, fault at {args.fault_at:g} s "
        f"(SIGSTOP for {args.stop_s:g} s); recordings in {out}")
    say(machine)
    results = []
    for i, fault in enumerate(rows):
        rec = out / f"{fault.name}.rrd"
        cmd = [sys.executable, "-m", "robot_stack", "launch", args.config, "--mode", "realtime",
               "--duration", str(args.duration), "--record", str(rec)]
        say(f"[{i + 1}/{len(rows)}] {fault.name}: robot-stack launch {' '.join(cmd[4:])} ...")
        runres = run_with_fault(cmd, fault, args.duration, args.fault_at, args.stop_s, args.timeout_s)
        if runres["fault_monotonic"] is None or not rec.is_file():
            results.append({"fault": fault.name, "node": fault.node, "signal": fault.how, "expected": fault.expected,
                            "exit_code": runres["exit_code"], "pass": False,
                            "failures": ["the set did not start, or left no recording"],
                            "output_tail": runres["output"][-3000:]})
            say(f"    FAIL: no run ({runres['output'][-1500:]})")
            continue
        data = read_recording(rec, keep=_keep)
        spec = json.loads(data.documents["/launch/config"])["spec"]
        r = evaluate(fault, runres, data, spec, args.settle_s)
        r["recording"] = str(rec)
        results.append(r)
        say("    " + format_table([r])[2])
    ok = all(r["pass"] for r in results)
    result = {"benchmark": "faults", "config": args.config, "duration_s": args.duration, "fault_at_s": args.fault_at,
              "stop_s": args.stop_s, "settle_s": args.settle_s, "machine": machine, "rows": results, "pass": ok,
              "thresholds": {"detect_ms": 1e3 * DETECT_LIMIT_S, "fallback_periods_after_detect": FALLBACK_PERIODS,
                             "base_drop_cm": 100 * DROP_LIMIT_M, "base_drop_wbc_lost_cm": 100 * DROP_LIMIT_WBC_LOST_M,
                             "fall_base_z_m": FALL_BASE_Z_M}}
    (out / "faults.json").write_text(json.dumps(result, indent=1, default=float) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(result, default=float))
    else:
        full = [r for r in results if "detect_ms" in r]
        print("\n".join(format_table(full)))
        for r in results:
            if "detect_ms" not in r:
                print(f"{r['fault']:<15} FAIL: {'; '.join(r['failures'])}")
        print(f"thresholds: detect <= {1e3 * DETECT_LIMIT_S:.0f} ms (kills), fallback <= {FALLBACK_PERIODS} periods "
              f"of the dependant after the detection (undetected: after its own staleness bound), base drop <= "
              f"{100 * DROP_LIMIT_M:.0f} cm (WBC lost: {100 * DROP_LIMIT_WBC_LOST_M:.0f} cm), no fall, no rows lost")
        print(machine)
        print(f"result: {out / 'faults.json'}; {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1
