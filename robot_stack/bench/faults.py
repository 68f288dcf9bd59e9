"""`robot-stack bench faults [--json] [--config PATH] [--only ROW]`: what the door set does when a node is lost,
its messages are lost, late, copied, reordered or corrupt, a CPU is taken from it, or its launcher is killed.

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

The rows of injected faults, the CPU hog and the launcher's kill (after the eight above):

- loss-10pct, delay-5ms (1 % of the messages 5 ms late), duplicate (10 %), reorder (10 %): on
  every topic (sensors, estimate, plan, tau) at once; nan-sensors, nan-estimate, nan-plan,
  nan-tau: NaN copies of that topic's newest message at 1 kHz; malformed-*, wrong-version-*:
  such messages at 1 kHz on one topic, and on all four at once (-all). Each is a [faults.TOPIC] table (start_s = --fault-at,
  stop_s = 3 s later) appended to a copy of the config (written beside the recording), so the
  publishing nodes inject it themselves (robot_stack/runtime/fault_injection.py);
- hog-cpu0, hog-cpu1: a host_disturbance process at SCHED_FIFO 90 (above every node and Zenoh
  thread of the door set) busy for 50 ms on that CPU at --fault-at;
- kill-launcher: the launcher SIGKILLed at --fault-at.

Their figures: the base drop is the largest height by which the true base is below the MPC's
planned base height (base_plan_z, interpolated at the plant's ticks) from the fault to 1 s
(--settle-s) after its window: these rows keep the door task running and its plan moves the
base by +-3 cm (the set's timing shifts that motion by a few hundred ms from run to run);
plant hold: its first hold in that span; injected / counted (cumulative counters between
COUNT_LEAD_S before the window's start and its end + settle, per topic and receiving node,
summed in the table):
junk: the publisher's `corrupted` = the receiver's refused + pushed out unread (less the valid
ones pushed out), and the valid messages it took >= 99 % of those published; loss: `dropped`
against published minus taken (within 1 % of the published); duplicate / reorder: duplicated +
reordered = refused (within 1: the transport may drop the original of a copy under
congestion); delay: delayed against refused (overtaken late ones), reported only.
kill-launcher: no node process alive 2 s after the kill (each has PR_SET_PDEATHSIG), and the
recording, read as the killed launcher left it, holds telemetry up to at most 1 s before the
kill ([recording] flush_period_s: 0.5 s).

Pass, per row: the expected end (the set stops when the plant is lost, else it runs to the
end); detect <= 100 ms when the launcher declares the failure (every kill); the fallback no
later than 2 periods of the dependant after the detection, or, when nothing is declared, than
the dependant's own staleness bound (its input's max_age_s, or the plant's hold delay) plus 2
periods after the fault; base drop <= 2 cm (<= 5 cm when the WBC is lost); no fall; no
telemetry rows lost by the survivors. The injected rows and the hog: no node declared failed,
the set runs to the end, base <= 2 cm below the plan, no fall, no rows lost, every count as
above. Exit code 0 when every row passes, 1 otherwise.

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

from robot_stack.bench.soak import stop_group

DEFAULT_CONFIG = Path("configs") / "launch" / "b1_z1_door.toml"
DETECT_LIMIT_S = 0.1          # the launcher notices a lost node within this
FALLBACK_PERIODS = 2          # a dependant is in its fallback this many of its periods after the detection
DROP_LIMIT_M = 0.02           # base height drop allowed ...
DROP_LIMIT_WBC_LOST_M = 0.05  # ... and when the WBC is lost
FALL_BASE_Z_M = 0.30          # a base lower than this has fallen (the B1 stands at ~0.52 m)
OUTPUT_TAIL_LINES = 200


TOPICS = {"sensors": "b1_z1/sensors", "estimate": "b1_z1/estimate", "plan": "b1_z1/plan", "tau": "b1_z1/tau"}
WINDOW_S = 3.0                # an injected fault's window: from --fault-at, this long
# The injected / counted figures start this long before the window [s]: a batch's counters are
# taken when it is shipped, at the end of the tick of its last row (an MPC tick and its prepare:
# tens of ms, more on a busy host), but stand at that row's wake-up, so a bound at the window's
# start splits the first injected messages between the publisher's snapshot and the receiver's.
# Nothing is injected before the window.
COUNT_LEAD_S = 0.5
JUNK_RATE_HZ = 1000.0
VALID_USED_MIN = 0.99         # a junk flood leaves the receivers at least this fraction of the valid messages
HOG_MS = 50.0                 # the CPU hog's one burst
HOG_PRIORITY = 90             # SCHED_FIFO, above every node and Zenoh thread of the door set
FLUSH_LAG_LIMIT_S = 1.0       # a killed launcher's recording holds the telemetry up to this long before the kill
ORPHAN_WAIT_S = 2.0


@dataclass(frozen=True)
class Fault:
    name: str
    node: str
    how: str                    # "kill" | "stop" (of the node) | "inject" ([faults]) | "hog" | "kill-launcher"
    expected: str
    dependant: str | None       # the node whose fallback is timed
    signal_scalar: str | None   # its scalar that shows the fallback
    increment: bool = False     # the fallback shows as an increment (a counter), not as 1
    inject: tuple = ()          # ("topic", {fault table}) pairs of an "inject" row
    cpus: tuple = ()            # the CPUs the hog takes in turn (one burst: the first)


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
    return rows + injected_faults()


def _every_topic(**table) -> tuple:
    return tuple((topic, dict(table)) for topic in TOPICS.values())


def injected_faults() -> list[Fault]:
    """The rows of injected message faults ([faults.TOPIC] on every topic for WINDOW_S from the
    fault time), the CPU hog and the launcher's SIGKILL."""
    junk = dict(corrupt_rate_hz=JUNK_RATE_HZ)
    rows = [
        Fault("loss-10pct", "-", "inject", "10 % of the messages of every topic lost: the nodes run on the newest "
              "ones they have", None, None, inject=_every_topic(loss=0.1)),
        Fault("delay-5ms", "-", "inject", "1 % of the messages of every topic 5 ms late: a late message older than "
              "the newest one held is refused", None, None, inject=_every_topic(delay_ms=5.0, delay_fraction=0.01)),
        Fault("duplicate", "-", "inject", "10 % of the messages of every topic sent twice: every copy refused",
              None, None, inject=_every_topic(duplicate=0.1)),
        Fault("reorder", "-", "inject", "10 % of the messages of every topic swapped with the next: every overtaken "
              "one refused", None, None, inject=_every_topic(reorder=0.1)),
    ]
    rows += [Fault(f"nan-{short}", "-", "inject", f"NaN copies of the {short} at 1 kHz: every one refused, the valid "
                   f"ones still used", None, None, inject=((topic, dict(corrupt="nan", **junk)),))
             for short, topic in TOPICS.items()]
    for kind in ("malformed", "wrong_version"):
        name, what = kind.replace("_", "-"), kind.replace("_", " ")
        rows += [Fault(f"{name}-{short}", "-", "inject", f"{what} messages at 1 kHz on the {short}: every one "
                       f"refused, the valid ones still used", None, None, inject=((topic, dict(corrupt=kind, **junk)),))
                 for short, topic in TOPICS.items()]
        rows.append(Fault(f"{name}-all", "-", "inject", f"{what} messages at 1 kHz on every topic at once: every one "
                          f"refused, the valid ones still used", None, None, inject=_every_topic(corrupt=kind, **junk)))
    rows += [Fault(f"hog-cpu{c}", "-", "hog", f"a SCHED_FIFO {HOG_PRIORITY} process busy {HOG_MS:g} ms on CPU {c}: "
                   f"the set rides it out", None, None, cpus=(c,)) for c in (0, 1)]
    rows.append(Fault("kill-launcher", "launcher", "kill-launcher", "SIGKILL of the launcher: every node dies with it, "
                      f"the recording readable up to <= {FLUSH_LAG_LIMIT_S:g} s before the kill", None, None))
    return rows


def fault_tables(fault: Fault, start_s: float, stop_s: float) -> str:
    """The [faults.TOPIC] tables of an "inject" row (TOML)."""
    lines = []
    for topic, table in fault.inject:
        lines.append(f'\n[faults."{topic}"]')
        for key, value in {**table, "start_s": start_s, "stop_s": stop_s}.items():
            lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"


def hog_pattern(fault: Fault, path: Path) -> Path:
    """A host_disturbance pattern of one HOG_MS burst on the row's CPU (its first burst is at its start)."""
    path.write_text(f"priority = {HOG_PRIORITY}\nburst_ms = {HOG_MS}\nburst_period_ms = 100000.0\nstall_ms = 0.0\n"
                    f"stall_period_s = 100000.0\ncpus = {list(fault.cpus)}\n", encoding="utf-8")
    return path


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
                   timeout_s: float, hog_config: Path | None = None) -> dict:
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
    hog = None
    try:
        if ready_event.wait(timeout_s) and ready:
            t_fault = float(ready["t0"]) + fault_at_s
            if fault.how == "inject":      # the nodes inject it themselves, from their [faults] window
                out["fault_monotonic"] = t_fault
                t_fault = -math.inf
            while (left := t_fault - time.monotonic()) > 0:
                time.sleep(min(left, 0.05) if left > 0.002 else 0.0)
            if fault.how == "hog":
                from robot_stack.bench import host_disturbance

                out["fault_monotonic"] = time.monotonic()
                hog = host_disturbance.start(hog_config, HOG_MS * 1e-3 + 0.01)
            elif fault.how == "kill-launcher":
                out["fault_monotonic"] = time.monotonic()
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10.0)
                out["orphans"] = _orphans([int(p) for p in ready["pids"].values()], ORPHAN_WAIT_S)
                for pid in out["orphans"]:     # not left behind by the bench either
                    os.kill(pid, signal.SIGKILL)
            elif fault.how in ("kill", "stop"):
                pid = int(ready["pids"][fault.node])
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
        if hog is not None:
            try:
                hog.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                hog.kill()
                hog.wait()
        if proc.poll() is None:
            stop_group(proc)
        reader.join(timeout=5.0)
    out["output"] = "".join(tail)
    return out


def _alive(pid: int) -> bool:
    """Whether pid runs (a zombie, dead but not reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def _orphans(pids: list[int], wait_s: float) -> list[int]:
    """The pids still running wait_s after the launcher's death (each dies with it: PR_SET_PDEATHSIG)."""
    give_up = time.monotonic() + wait_s
    while True:
        left = [p for p in pids if _alive(p)]
        if not left or time.monotonic() > give_up:
            return left
        time.sleep(0.02)


# -- the figures of one row from its recording --------------------------------------------------

_SCALARS = ("base_z", "body_contact", "hold_active", "estimate_hold_active", "fallback_ticks", "base_plan_z",
            "hold_ticks")


def _keep(entity: str) -> bool:
    return (entity.startswith("/launch") or entity.endswith("/summary") or entity.endswith("/info")
            or entity.endswith("/timing/compute_ms") or entity.endswith("/errors")
            or any(entity.endswith(f"/scalars/{s}") for s in _SCALARS)
            or "/faults/" in entity or entity.endswith(("/rejected", "/accepted", "/dropped_unread", "/published")))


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


# -- rows of injected faults, the hog and the launcher's kill -------------------------------------

def value_at(series: dict | None, wall_s: float) -> float:
    """A cumulative counter's value at wall time wall_s: its last point at or before it (0 before any)."""
    if not series or not series.get("value", np.zeros(0)).size:
        return 0.0
    idx = np.flatnonzero(series["wall_time"] <= wall_s)
    return float(series["value"][idx[-1]]) if idx.size else 0.0


def point_before(series: dict | None, wall_s: float) -> float:
    """The wall time [s] of a counter's last point at or before wall_s (0.0 before any)."""
    if not series or not series.get("value", np.zeros(0)).size:
        return 0.0
    idx = np.flatnonzero(series["wall_time"] <= wall_s)
    return float(series["wall_time"][idx[-1]]) if idx.size else 0.0


def interpolated(series: dict | None, wall_s: float) -> float:
    """A cumulative counter at wall time wall_s, linear between its points (from 0 at the start)."""
    if not series or not series.get("value", np.zeros(0)).size:
        return 0.0
    return float(np.interp(wall_s, np.concatenate([[0.0], series["wall_time"]]),
                           np.concatenate([[0.0], series["value"]])))


def drop_below_plan(z: dict | None, plan_z: dict | None, t_from: float, t_to: float) -> float | None:
    """The largest height [m] by which the true base (plant base_z) is below the MPC's planned base
    height (base_plan_z, interpolated on the plant's ticks) from t_from to t_to (wall times, s)."""
    if not z or not plan_z or not z.get("value", np.zeros(0)).size or not plan_z.get("value", np.zeros(0)).size:
        return None
    wall, value = z["wall_time"], z["value"]
    inside = (wall > t_from) & (wall <= t_to)
    if not inside.any():
        return None
    good = np.isfinite(plan_z["value"])
    planned = np.interp(wall[inside], plan_z["wall_time"][good], plan_z["value"][good])
    return max(0.0, float(np.nanmax(planned - value[inside])))


def injected_counts(fault: Fault, data, spec: dict, t_from: float, t_to: float) -> list[dict]:
    """Per faulted topic and receiving node, from the cumulative counters between t_from and t_to
    (wall times): what the publisher injected and what the receiver counted.

    - junk (corrupt): injected = corrupted; counted = refused (rejected) + pushed out unread, less
      the valid messages among those pushed out (a receiver that does not take its input for
      256 messages pushes out valid ones too: published - taken, at most the unread); must be
      equal; valid = good messages the receiver took / messages published (>= VALID_USED_MIN);
    - loss: injected = dropped; counted = published - taken by the receiver (the gaps it saw);
      equal within 1 % of the published;
    - duplicate, reorder: injected = duplicated + reordered; counted = refused (each copy and each
      overtaken message is old); equal within 1 (the transport may drop the original of a copy,
      or the message that overtook a held one, under congestion: the other is then taken);
    - delay: injected = delayed; counted = refused (the late ones that were overtaken): reported only.

    published, against what a receiver took, is the publisher's counter interpolated at the
    receiver's own counter points (the nodes ship their batches at different times: up to a
    telemetry period, 100 ms and ~40 messages at 400 Hz, apart).
    """
    out = []
    publisher = {t: n["name"] for n in spec["nodes"] for t in n["outputs"].values()}
    for topic, table in fault.inject:
        pub = publisher[topic]

        def d(entity: str) -> float:
            series = data.scalars.get(entity)
            return value_at(series, t_to) - value_at(series, t_from)

        f = {c: d(f"/nodes/{pub}/faults/{topic}/{c}") for c in ("sent", "dropped", "delayed", "reordered",
                                                                "duplicated", "corrupted")}
        out_series = data.scalars.get(f"/nodes/{pub}/outputs/{topic}/published")
        for n in spec["nodes"]:
            if topic not in {i["topic"] for i in n["inputs"].values()}:
                continue
            rec = n["name"]
            rejected = d(f"/nodes/{rec}/inputs/{topic}/rejected")
            accepted = d(f"/nodes/{rec}/inputs/{topic}/accepted")
            taken = data.scalars.get(f"/nodes/{rec}/inputs/{topic}/accepted")
            published = interpolated(out_series, point_before(taken, t_to)) \
                - interpolated(out_series, point_before(taken, t_from))
            unread = d(f"/nodes/{rec}/inputs/{topic}/dropped_unread")
            row = {"topic": topic, "publisher": pub, "receiver": rec, "published": published, "accepted": accepted,
                   "rejected": rejected, "dropped_unread": unread, **{f"injected_{k}": v for k, v in f.items()}}
            if table.get("corrupt", "none") != "none":
                valid_unread = min(unread, max(0.0, round(published - accepted)))
                row.update(kind="junk", injected=f["corrupted"], counted=rejected + unread - valid_unread,
                           valid_unread=valid_unread, valid_used=accepted / published if published else None)
                row["ok"] = row["injected"] == row["counted"] and row["injected"] > 0 and \
                    row["valid_used"] is not None and row["valid_used"] >= VALID_USED_MIN
            elif table.get("loss", 0.0):
                row.update(kind="loss", injected=f["dropped"], counted=published - accepted)
                row["ok"] = row["injected"] > 0 and abs(row["counted"] - row["injected"]) <= max(1.0, 0.01 * published)
            elif table.get("duplicate", 0.0) or table.get("reorder", 0.0):
                row.update(kind="copies", injected=f["duplicated"] + f["reordered"], counted=rejected)
                row["ok"] = row["injected"] > 0 and abs(row["counted"] - row["injected"]) <= 1.0
            else:
                row.update(kind="delay", injected=f["delayed"], counted=rejected, ok=f["delayed"] > 0)
            out.append(row)
    return out


def last_recorded_wall(data) -> float | None:
    """The latest wall time [s since t0] of any node's timing rows in the recording."""
    ends = [float(np.max(s["wall_time"])) for e, s in data.scalars.items()
            if e.endswith("/timing/compute_ms") and s.get("wall_time", np.zeros(0)).size]
    return max(ends) if ends else None


def evaluate_disturbance(fault: Fault, run: dict, data, spec: dict, window_s: float, settle_s: float) -> dict:
    """The figures and verdict of an "inject", "hog" or "kill-launcher" row (module docstring)."""
    t0 = float(run["ready"]["t0"])
    tf = run["fault_monotonic"] - t0
    t_end = tf + (window_s if fault.how == "inject" else HOG_MS * 1e-3) + settle_s
    events = data.logs.get("/launch/events", []) if data is not None else []
    failures = []
    result = {"fault": fault.name, "node": fault.node, "signal": fault.how, "expected": fault.expected,
              "exit_code": run["exit_code"], "detect_ms": None, "fallback_node": None, "fallback_signal": None,
              "fallback_ms": None, "fallback_after_detect_periods": None, "plant_hold_ms": None,
              "base_drop_cm": None, "base_z_min_m": None, "fell": None, "rows_lost": {}, "injected": None,
              "counted": None, "counts": []}
    if fault.how == "kill-launcher":
        orphans = run.get("orphans")
        result["orphans"] = orphans
        if orphans is None:
            failures.append("the launcher was not killed")
        elif orphans:
            failures.append(f"node processes left running: {orphans}")
        last = None if data is None else last_recorded_wall(data)
        result["recorded_until_s"] = last
        result["flush_lag_s"] = None if last is None else tf - last
        if last is None:
            failures.append("the recording is unreadable or holds no telemetry")
        elif tf - last > FLUSH_LAG_LIMIT_S:
            failures.append(f"the recording ends {tf - last:.2f} s before the kill (> {FLUSH_LAG_LIMIT_S:g} s)")
        result.update(pass_=not failures)
        result["pass"] = result.pop("pass_")
        result["failures"] = failures
        return result
    noticed = [text for level, text in events if level == "ERROR" and " failed: " in text]
    if noticed:
        failures.append(f"a node was declared failed: {noticed[0][:160]}")
    if any(level == "ERROR" and "stopping the set" in text for level, text in events) or run["exit_code"] is None:
        failures.append("the set did not run to the end")
    plant = "/nodes/plant/scalars"
    z = data.scalars.get(f"{plant}/base_z")
    drop = drop_below_plan(z, data.scalars.get("/nodes/mpc/scalars/base_plan_z"), tf, t_end)
    _, low = base_drop(z, tf, t_end)
    contact = data.scalars.get(f"{plant}/body_contact", {})
    touched = bool(np.any(contact.get("value", np.zeros(0))[contact.get("wall_time", np.zeros(0)) > tf] > 0.5)) \
        if contact else False
    fell = None if low is None else bool(low < FALL_BASE_Z_M or touched)
    hold = fallback_time(data.scalars.get(f"{plant}/hold_active"), tf, False)
    hold_ticks = data.scalars.get(f"{plant}/hold_ticks")
    held = value_at(hold_ticks, t_end) - value_at(hold_ticks, tf)
    wbc_fb = data.scalars.get("/nodes/wbc/scalars/fallback_ticks")
    result.update(base_drop_cm=None if drop is None else 100 * drop, base_z_min_m=low, fell=fell,
                  plant_hold_ms=None if hold is None or hold > t_end else 1e3 * (hold - tf),
                  plant_hold_ticks=held, wbc_fallback_ticks=value_at(wbc_fb, t_end) - value_at(wbc_fb, tf),
                  window_s=[tf, t_end])
    if drop is None:
        failures.append("no base height or plan after the fault")
    elif drop > DROP_LIMIT_M:
        failures.append(f"base {100 * drop:.1f} cm below the plan > {100 * DROP_LIMIT_M:.0f} cm")
    if fell:
        failures.append("fell")
    lost = {n["name"]: rows_lost(data, n["name"]) for n in spec["nodes"]}
    result["rows_lost"] = lost
    for n, k in lost.items():
        if k:
            failures.append(f"{n}: {k} telemetry rows lost")
        elif k is None:
            failures.append(f"{n}: no final counters")
    if fault.how == "inject":
        counts = injected_counts(fault, data, spec, tf - COUNT_LEAD_S, t_end)
        result["counts"] = counts
        result["injected"] = sum(c["injected"] for c in counts)
        result["counted"] = sum(c["counted"] for c in counts)
        for c in counts:
            if not c["ok"]:
                extra = "" if c.get("valid_used") is None else f", valid used {100 * c['valid_used']:.2f} %"
                failures.append(f"{c['topic']} -> {c['receiver']}: injected {c['injected']:.0f} ({c['kind']}), "
                                f"counted {c['counted']:.0f}{extra}")
    result["pass"] = not failures
    result["failures"] = failures
    return result


# -- output -----------------------------------------------------------------------------------

def _f(v, fmt: str = ".1f") -> str:
    return "-" if v is None else format(v, fmt)


def format_table(rows: list[dict]) -> list[str]:
    head = (f"{'fault':<22} {'detect ms':>9} {'fallback ms':>16} {'plant hold ms':>13} {'drop cm':>8} "
            f"{'fell':>5} {'rows lost':>10} {'injected/counted':>17}  verdict")
    lines = [head, "-" * len(head)]
    for r in rows:
        fb = "-" if r["fallback_node"] is None else f"{r['fallback_node']} {_f(r['fallback_ms'])}"
        lost = sum(v for v in r["rows_lost"].values() if v) if r["rows_lost"] else 0
        fell = "-" if r["fell"] is None else ("yes" if r["fell"] else "no")
        counts = "-" if r.get("injected") is None else f"{r['injected']:.0f}/{r['counted']:.0f}"
        lines.append(f"{r['fault']:<22} {_f(r['detect_ms']):>9} {fb:>16} {_f(r['plant_hold_ms']):>13} "
                     f"{_f(r['base_drop_cm'], '.2f'):>8} {fell:>5} {lost:>10} {counts:>17}  "
                     f"{'PASS' if r['pass'] else 'FAIL'}")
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
            and args.settle_s >= 0 and args.fault_at + WINDOW_S + args.settle_s < args.duration):
        return error(f"need 0 < --fault-at, --fault-at + --stop-s < --duration, --stop-s > 0, --settle-s >= 0, "
                     f"--fault-at + {WINDOW_S:g} s (an injected fault's window) + --settle-s < --duration")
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
        config, hog = args.config, None
        if fault.how == "inject":   # the launch config with the row's [faults.TOPIC] tables
            config = str(out / f"{fault.name}.toml")
            Path(config).write_text(Path(args.config).read_text(encoding="utf-8")
                                    + fault_tables(fault, args.fault_at, args.fault_at + WINDOW_S), encoding="utf-8")
        elif fault.how == "hog":
            hog = hog_pattern(fault, out / f"{fault.name}.hog.toml")
        cmd = [sys.executable, "-m", "robot_stack", "launch", config, "--mode", "realtime",
               "--duration", str(args.duration), "--record", str(rec)]
        say(f"[{i + 1}/{len(rows)}] {fault.name}: robot-stack launch {' '.join(cmd[4:])} ...")
        runres = run_with_fault(cmd, fault, args.duration, args.fault_at, args.stop_s, args.timeout_s, hog)
        if fault.how == "kill-launcher" and runres["fault_monotonic"] is not None:
            try:
                data = read_recording(rec, keep=_keep) if rec.is_file() else None
            except Exception as exc:   # noqa: BLE001 (a recording cut short may not read: that is the finding)
                say(f"    the recording does not read: {exc}")
                data = None
            r = evaluate_disturbance(fault, runres, data, {}, WINDOW_S, args.settle_s)
            r["recording"] = str(rec)
            results.append(r)
            say("    " + format_table([r])[2])
            continue
        if runres["fault_monotonic"] is None or not rec.is_file():
            results.append({"fault": fault.name, "node": fault.node, "signal": fault.how, "expected": fault.expected,
                            "exit_code": runres["exit_code"], "pass": False,
                            "failures": ["the set did not start, or left no recording"],
                            "output_tail": runres["output"][-3000:]})
            say(f"    FAIL: no run ({runres['output'][-1500:]})")
            continue
        data = read_recording(rec, keep=_keep)
        spec = json.loads(data.documents["/launch/config"])["spec"]
        if fault.how in ("kill", "stop"):
            r = evaluate(fault, runres, data, spec, args.settle_s)
        else:
            r = evaluate_disturbance(fault, runres, data, spec, WINDOW_S, args.settle_s)
        r["recording"] = str(rec)
        results.append(r)
        say("    " + format_table([r])[2])
    ok = all(r["pass"] for r in results)
    result = {"benchmark": "faults", "config": args.config, "duration_s": args.duration, "fault_at_s": args.fault_at,
              "stop_s": args.stop_s, "settle_s": args.settle_s, "machine": machine, "rows": results, "pass": ok,
              "thresholds": {"detect_ms": 1e3 * DETECT_LIMIT_S, "fallback_periods_after_detect": FALLBACK_PERIODS,
                             "base_drop_cm": 100 * DROP_LIMIT_M, "base_drop_wbc_lost_cm": 100 * DROP_LIMIT_WBC_LOST_M,
                             "fall_base_z_m": FALL_BASE_Z_M, "valid_used_min": VALID_USED_MIN,
                             "flush_lag_s": FLUSH_LAG_LIMIT_S}, "window_s": WINDOW_S}
    (out / "faults.json").write_text(json.dumps(result, indent=1, default=float) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(result, default=float))
    else:
        full = [r for r in results if "detect_ms" in r]
        print("\n".join(format_table(full)))
        for r in results:
            if "detect_ms" not in r:
                print(f"{r['fault']:<22} FAIL: {'; '.join(r['failures'])}")
        print(f"thresholds: detect <= {1e3 * DETECT_LIMIT_S:.0f} ms (kills), fallback <= {FALLBACK_PERIODS} periods "
              f"of the dependant after the detection (undetected: after its own staleness bound), base drop <= "
              f"{100 * DROP_LIMIT_M:.0f} cm (WBC lost: {100 * DROP_LIMIT_WBC_LOST_M:.0f} cm; injected faults and the "
              f"hog: below the plan), no fall, no rows lost; injected = counted, valid messages used >= "
              f"{100 * VALID_USED_MIN:.0f} %; launcher killed: no node left, recording <= {FLUSH_LAG_LIMIT_S:g} s "
              f"behind")
        print(machine)
        print(f"result: {out / 'faults.json'}; {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1
