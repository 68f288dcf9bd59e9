"""Read a run's `.rrd` back with Rerun's own reader and judge it against the budgets stored in it.

Per node: achieved rate (ticks over the span of the wall-time timeline; simulated time in
lockstep), compute time percentiles, deadline misses = ticks that finished after their
deadline (or started more than a period late) + ticks skipped after such a stall, as a
fraction of the deadlines that passed, and per input the latency (age of each message when
first seen, from the stamp of its source data), stale ticks and rejected messages.

Only the file is needed: the launch spec (rates, budgets) and each node's identity are
static documents in the recording (see recording.py for the entity paths).
"""

from __future__ import annotations

import json
import math
import warnings
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class RecordingData:
    """What a recording holds, by entity path: documents, scalar series and text logs."""

    documents: dict[str, str] = field(default_factory=dict)
    scalars: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # path -> {value, sim_time, wall_time}
    logs: dict[str, list[tuple[str, str]]] = field(default_factory=lambda: defaultdict(list))


def read_recording(path: str | Path, keep: Callable[[str], bool] | None = None) -> RecordingData:
    """All documents, scalars (sorted by wall time) and text logs of an `.rrd` file (only the
    entity paths for which `keep(path)` is true, when given)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"recording not found: {p}")
    out = RecordingData()
    parts: dict[str, dict[str, list[np.ndarray]]] = defaultdict(lambda: defaultdict(list))
    with warnings.catch_warnings():
        # A file whose writer was killed has no footer; it is still read whole (see `complete`).
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        try:
            reader = RrdReader(str(p))
        except RuntimeError as exc:
            raise ValueError(f"{p}: not a readable Rerun recording: {exc}") from exc
    for chunk in reader.stream():
        entity = str(chunk.entity_path)
        if keep is not None and not keep(entity):
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "TextDocument:text" in names:
            for texts in batch.column("TextDocument:text").to_pylist():
                if texts:
                    out.documents[entity] = texts[0]
        if "TextLog:text" in names:
            levels = batch.column("TextLog:level").to_pylist() if "TextLog:level" in names else None
            for i, texts in enumerate(batch.column("TextLog:text").to_pylist()):
                level = (levels[i] or ["INFO"])[0] if levels else "INFO"
                for text in texts or []:
                    out.logs[entity].append((level, text))
        if "Scalars:scalars" in names:
            parts[entity]["value"].append(batch.column("Scalars:scalars").flatten().to_numpy(zero_copy_only=False))
            for timeline in ("sim_time", "wall_time"):
                if timeline in names:
                    col = batch.column(timeline).cast(pa.int64()).to_numpy(zero_copy_only=False)
                    parts[entity][timeline].append(col.astype(np.float64) * 1e-9)
    for entity, cols in parts.items():
        arrays = {k: np.concatenate(v) for k, v in cols.items()}
        if "wall_time" in arrays and len(arrays["wall_time"]) == len(arrays["value"]):
            order = np.argsort(arrays["wall_time"], kind="stable")
            arrays = {k: v[order] for k, v in arrays.items()}
        out.scalars[entity] = arrays
    return out


def _pct(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else math.nan


def inspect_recording(path: str | Path, data: RecordingData | None = None) -> dict:
    """The report: per node rate, compute, misses, input latencies and a verdict against the
    budgets (`data`: the recording at `path` if already read)."""
    data = read_recording(path) if data is None else data
    if "/launch/config" not in data.documents:
        raise ValueError(f"{path}: not a robot_stack recording (no /launch/config)")
    launch = json.loads(data.documents["/launch/config"])
    spec = launch["spec"]
    mode = launch["mode"]
    nodes = []
    all_met = True
    for ns in spec["nodes"]:
        name = ns["name"]
        base = f"/nodes/{name}"
        info = json.loads(data.documents.get(f"{base}/info", "{}"))
        summary = json.loads(data.documents.get(f"{base}/summary", "{}"))
        compute = data.scalars.get(f"{base}/timing/compute_ms", {})
        c_ms = compute.get("value", np.zeros(0))
        ticks = int(c_ms.size)
        clock = compute.get("sim_time" if mode == "lockstep" or mode == "distributed-lockstep" else "wall_time",
                            np.zeros(0))
        rate = (ticks - 1) / (clock[-1] - clock[0]) if ticks > 1 and clock[-1] > clock[0] else 0.0
        miss = data.scalars.get(f"{base}/timing/deadline_miss", {}).get("value", np.zeros(0))
        late_ticks = int(np.nansum(miss))
        skipped = int(summary.get("skipped_ticks", 0))
        misses = late_ticks + skipped  # a skipped tick is a deadline that passed without a tick
        lateness = data.scalars.get(f"{base}/timing/lateness_ms", {}).get("value", np.zeros(0))
        period = data.scalars.get(f"{base}/timing/period_ms", {}).get("value", np.zeros(0))
        cpu = data.scalars.get(f"{base}/timing/cpu_ms", {}).get("value", np.zeros(0))
        loop_cpu = data.scalars.get(f"{base}/timing/loop_cpu_ms", {}).get("value", np.zeros(0))
        loop_cpu = loop_cpu[np.isfinite(loop_cpu)]
        inputs = []
        for port, topic in info.get("inputs", {p: i["topic"] for p, i in ns["inputs"].items()}).items():
            lat = data.scalars.get(f"{base}/inputs/{topic}/latency_ms", {}).get("value", np.zeros(0))
            stale = data.scalars.get(f"{base}/inputs/{topic}/stale", {}).get("value", np.zeros(0))
            arrival = data.scalars.get(f"{base}/inputs/{topic}/arrival_latency_ms", {}).get("value", None)
            inputs.append({
                "port": port, "topic": topic,
                "latency_ms": {"p50": _pct(lat, 50), "p99": _pct(lat, 99),
                               "max": float(lat.max()) if lat.size else math.nan},
                "messages": int(lat.size),
                "arrival_latency_ms": None if arrival is None else {
                    "p50": _pct(arrival, 50), "p99": _pct(arrival, 99),
                    "max": float(arrival.max()) if arrival.size else math.nan, "messages": int(arrival.size)},
                "stale_ticks": int(np.nansum(stale)),
                "rejected": int(sum(v for k, v in summary.items()
                                    if k.startswith(f"in/{topic}/rejected_"))),
                "rejected_by_reason": {k.rsplit("/", 1)[1]: int(v) for k, v in summary.items()
                                       if k.startswith(f"in/{topic}/rejected_")},
            })
        errors = [text for level, text in data.logs.get(f"{base}/errors", []) if level in ("ERROR", "CRITICAL")]
        checks = []
        budget = info.get("budget", {})
        if budget.get("min_rate_hz"):
            checks.append({"check": "rate_hz >= min_rate_hz", "value": rate, "limit": budget["min_rate_hz"],
                           "ok": rate >= budget["min_rate_hz"]})
        miss_fraction = misses / (ticks + skipped) if ticks else 1.0
        max_miss = budget.get("max_deadline_miss_fraction", spec["max_deadline_miss_fraction"])
        checks.append({"check": "deadline_miss_fraction <= max", "value": miss_fraction, "limit": max_miss,
                       "ok": ticks > 0 and miss_fraction <= max_miss})
        if budget.get("compute_p99_ms"):
            p99 = _pct(c_ms, 99)
            checks.append({"check": "compute_p99_ms <= budget", "value": p99, "limit": budget["compute_p99_ms"],
                           "ok": p99 <= budget["compute_p99_ms"]})
        for topic, limit in (budget.get("latency_p99_ms") or {}).items():
            rec = next((i for i in inputs if i["topic"] == topic), None)
            value = rec["latency_ms"]["p99"] if rec else math.nan
            checks.append({"check": f"latency_p99_ms[{topic}] <= budget", "value": value, "limit": limit,
                           "ok": bool(value <= limit)})
        for topic, limit in (budget.get("arrival_latency_p99_ms") or {}).items():
            if mode != "realtime":
                continue  # arrival is measured on the wall clock of a real-time run only
            rec = next((i for i in inputs if i["topic"] == topic), None)
            value = rec["arrival_latency_ms"]["p99"] if rec and rec["arrival_latency_ms"] else math.nan
            checks.append({"check": f"arrival_latency_p99_ms[{topic}] <= budget", "value": value, "limit": limit,
                           "ok": bool(value <= limit)})
        checks.append({"check": "no errors", "value": len(errors), "limit": 0, "ok": not errors})
        checks.append({"check": "recording complete (final counters present)", "value": float(bool(summary)),
                       "limit": 1, "ok": bool(summary)})
        if summary and "ticks" in summary:
            # every tick the node counted has its telemetry row (a lost batch would hide its ticks)
            checks.append({"check": "telemetry rows == ticks the node counted", "value": ticks,
                           "limit": float(summary["ticks"]), "ok": ticks == int(summary["ticks"])})
        for c in checks:
            c["ok"], c["value"] = bool(c["ok"]), float(c["value"])
        met = all(c["ok"] for c in checks)
        all_met = all_met and met
        nodes.append({
            "name": name, "pid": int(info.get("pid", 0)), "class": ns["class_path"],
            "target_hz": float(ns["rate_hz"]), "rate_hz": float(rate), "ticks": ticks,
            "compute_ms": {"p50": _pct(c_ms, 50), "p99": _pct(c_ms, 99),
                           "max": float(c_ms.max()) if c_ms.size else math.nan},
            "period_ms": {"p50": _pct(period, 50), "p99": _pct(period, 99)},
            # the node thread's own CPU time per tick (compute_ms minus preemption); absent in old recordings
            "cpu_ms": ({"p50": _pct(cpu, 50), "p99": _pct(cpu, 99), "max": float(cpu.max())} if cpu.size else None),
            # the thread's CPU over its whole loop per tick (inputs, waits, telemetry too) and the
            # share of one core that is (mean / period); absent in lockstep and old recordings
            "loop_cpu_ms": ({"p50": _pct(loop_cpu, 50), "p99": _pct(loop_cpu, 99),
                             "core_share": float(loop_cpu.mean() * ns["rate_hz"] * 1e-3)} if loop_cpu.size else None),
            "lateness_ms": {"p50": _pct(lateness, 50), "p99": _pct(lateness, 99),
                            "max": float(lateness.max()) if lateness.size else math.nan},
            "deadline_misses": misses, "deadline_miss_fraction": miss_fraction,
            "late_ticks": late_ticks, "skipped_ticks": skipped,
            "exit_code": summary.get("exit_code"),
            "inputs": inputs, "errors": errors, "checks": checks, "budgets_met": met,
        })
    events = [text for _, text in data.logs.get("/launch/events", [])]
    failures = [text for level, text in data.logs.get("/launch/events", []) if level in ("ERROR", "CRITICAL")]
    # the whole set's CPU over the run, every thread of every process (real-time runs; older
    # recordings have none)
    set_cpu = json.loads(data.documents["/launch/cpu"]) if "/launch/cpu" in data.documents else None
    return {"recording": str(path), "mode": mode, "config": spec["source"], "machine": launch.get("machine"),
            "budgets_met": all_met and not failures, "nodes": nodes, "failures": failures, "events": events,
            "set_cpu": set_cpu}


def format_report(report: dict) -> str:
    """A human-readable table of an `inspect_recording` report."""
    lines = [f"recording: {report['recording']}  (mode {report['mode']}, config {report['config']})"]
    m = report.get("machine")
    if m:
        lines.append(f"machine: {m.get('cpu')} | {m.get('cores')} cores | {m.get('os')} | Python {m.get('python')} | "
                     f"reference work {m.get('reference_work_us')} us at the start (robot_stack.machine)")
    header = (f"{'node':<12} {'pid':>7} {'target':>8} {'rate':>9} {'ticks':>7} {'compute p50/p99/max ms':>24} "
              f"{'misses (late+skipped)':>22} {'late p99':>9}  verdict")
    lines.append(header)
    lines.append("-" * len(header))
    for n in report["nodes"]:
        c = n["compute_ms"]
        lines.append(f"{n['name']:<12} {n['pid']:>7} {n['target_hz']:>8.1f} {n['rate_hz']:>9.2f} {n['ticks']:>7} "
                     f"{c['p50']:>8.3f}/{c['p99']:.3f}/{c['max']:.3f} "
                     f"{n['late_ticks']:>5}+{n['skipped_ticks']:<5} ({100 * n['deadline_miss_fraction']:5.2f}%) "
                     f"{n['lateness_ms']['p99']:>7.3f}  {'ok' if n['budgets_met'] else 'MISSED'}")
        cpu = n.get("cpu_ms")
        if cpu:
            lines.append(f"    own CPU time per tick p50 {cpu['p50']:.3f} ms  p99 {cpu['p99']:.3f} ms  "
                         f"max {cpu['max']:.3f} ms  (compute minus preemption)")
        loop = n.get("loop_cpu_ms")
        if loop:
            lines.append(f"    control thread's CPU per period p50 {loop['p50']:.3f} ms  p99 {loop['p99']:.3f} ms  "
                         f"= {100 * loop['core_share']:.1f} % of a core (its loop: inputs, waits, telemetry too)")
        for i in n["inputs"]:
            lat = i["latency_ms"]
            lines.append(f"    input {i['port']:<12} {i['topic']:<24} latency p50 {lat['p50']:.3f} ms  "
                         f"p99 {lat['p99']:.3f} ms  stale ticks {i['stale_ticks']}  rejected {i['rejected']}")
            arr = i.get("arrival_latency_ms")
            if arr:
                lines.append(f"    {'':<12}       {'':<24} arrival p50 {arr['p50']:.3f} ms  p99 {arr['p99']:.3f} ms  "
                             f"max {arr['max']:.3f} ms  ({arr['messages']} messages)")
        for ch in n["checks"]:
            if not ch["ok"]:
                lines.append(f"    MISSED {ch['check']}: {ch['value']} vs {ch['limit']}")
        for e in n["errors"]:
            lines.append("    error: " + e.strip().replace("\n", "\n    "))
    cpu = report.get("set_cpu")
    if cpu:
        lines.append(f"the set's CPU (every thread of every process) over {cpu['window_s']:.1f} s: "
                     f"{cpu['cores']:.2f} cores (" + ", ".join(f"{n} {c:.2f}" for n, c in cpu["cores_by_process"].items())
                     + ")")
    for e in report["events"]:
        lines.append(f"event: {e}")
    lines.append(f"budgets met: {report['budgets_met']}")
    return "\n".join(lines)
