"""In-process lockstep on simulated time: deterministic, fast, no transport, same nodes and bytes.

Ticks are scheduled in integer nanoseconds (`NodeSpec.tick_ns(k)`: offset + k * period, on the node's grid), ties broken by the
node order in the config, and every published payload is delivered before the next
tick starts, so the same seed gives bit-identical results. Messages go through the
same encode/decode as over Zenoh.
"""

from __future__ import annotations

import heapq
import os
import time
import uuid
from dataclasses import dataclass, field

import numpy as np

from robot_stack.config import Config
from robot_stack.machine import machine_info
from robot_stack.runtime.launch_config import LaunchSpec
from robot_stack.runtime.node import build_node, load_node_class
from robot_stack.runtime.node_runner import NodeRunner
from robot_stack.runtime.recording import Recorder, scene_class_paths

TELEMETRY_CAPACITY = 4096


@dataclass
class LockstepResult:
    """Per-node telemetry columns (name -> array) and counters of an in-process run."""

    columns: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    counters: dict[str, dict[str, float]] = field(default_factory=dict)
    events: list[tuple[str, str, str]] = field(default_factory=list)
    nodes: dict[str, object] = field(default_factory=dict)
    exit_code: int = 0


def build_runners(spec: LaunchSpec) -> list[NodeRunner]:
    runners = []
    for ns in spec.nodes:
        cls = load_node_class(ns.class_path)
        node = build_node(cls, Config.from_dict(ns.params, source=f"{spec.source} [nodes.{ns.name}.params]"),
                          ns.seed, ns.rate_hz)
        runners.append(NodeRunner(ns, node, TELEMETRY_CAPACITY))
    return runners


def schedule(spec: LaunchSpec, duration_s: float):
    """Yield (t_ns, node index) of every tick in [0, duration_s), in execution order."""
    end_ns = int(round(duration_s * 1e9))
    heap = [(ns.tick_ns(0), i) for i, ns in enumerate(spec.nodes)]
    heapq.heapify(heap)
    counts = [0] * len(spec.nodes)
    while heap:
        t_ns, i = heapq.heappop(heap)
        if t_ns >= end_ns:
            continue
        yield t_ns, i
        counts[i] += 1
        ns = spec.nodes[i]
        heapq.heappush(heap, (ns.tick_ns(counts[i]), i))


def run_lockstep(spec: LaunchSpec, duration_s: float, record_path: str | None = None) -> LockstepResult:
    """Run every node in this process on simulated time for `duration_s` seconds."""
    runners = build_runners(spec)
    subscribers: dict[str, list[tuple[NodeRunner, str]]] = {}
    for r in runners:
        for port, inp in r.spec.inputs.items():
            subscribers.setdefault(inp.topic, []).append((r, port))
    recorder = None
    if record_path:
        recorder = Recorder(record_path, str(uuid.uuid4()))
        write_header(recorder, spec, "lockstep", {r.spec.name: os.getpid() for r in runners})
        rate = attach_scenes(recorder, spec)
        for r in runners:
            r.set_display(rate)
    result = LockstepResult()
    batches: dict[str, list] = {r.spec.name: [] for r in runners}
    last_t = [None] * len(runners)
    wall0 = time.perf_counter()
    try:
        for t_ns, i in schedule(spec, duration_s):
            r = runners[i]
            t = t_ns * 1e-9
            start = time.perf_counter()
            try:
                published = r.tick(t, t, start - wall0)
                for topic, payload in published:
                    for sub, port in subscribers.get(topic, ()):
                        sub.offer(port, payload)
                r.after_publish(t)
            except Exception:
                result.exit_code = 1
                break
            finally:
                for level, text in r.drain_events():
                    result.events.append((r.spec.name, level, text))
                    if recorder:
                        recorder.event(f"/nodes/{r.spec.name}/errors", level, text, start - wall0)
            compute = time.perf_counter() - start
            period = r.spec.period_ns * 1e-9 if last_t[i] is None else t - last_t[i]
            last_t[i] = t
            batch = r.record(t, start - wall0, compute, period, 0.0, False)
            if batch is not None:
                batches[r.spec.name].append(batch)
                if recorder:
                    recorder.add(batch)
    finally:
        for r in runners:
            batch = r.take_batch()
            if batch is not None:
                batches[r.spec.name].append(batch)
                if recorder:
                    recorder.add(batch)
            result.counters[r.spec.name] = dict(r.counters)
            result.nodes[r.spec.name] = r.node
            close = getattr(r.node, "close", None)
            if callable(close):
                close()
        if recorder:
            recorder.close({r.spec.name: {"exit_code": result.exit_code} for r in runners})
    for name, bs in batches.items():
        if bs:
            rows = np.concatenate([b.rows for b in bs], axis=0)
            result.columns[name] = {c: rows[:, j] for j, c in enumerate(bs[0].columns)}
    return result


def attach_scenes(recorder: Recorder, spec: LaunchSpec) -> float:
    """Build the scene loggers the set's node classes name (recording.py); the display rate
    [Hz of sim time] the nodes are to give frames at (0: no scene)."""
    recorder.attach_scenes(spec.to_dict(), scene_class_paths([load_node_class(ns.class_path) for ns in spec.nodes]))
    return recorder.settings.display_rate_hz if recorder.scenes else 0.0


def write_header(recorder: Recorder, spec: LaunchSpec, mode: str, pids: dict[str, int]) -> None:
    """Store the launch spec, the mode, the machine (with its reference work time, measured
    now) and each node's identity in the recording."""
    recorder.log_json("/launch/config", {"mode": mode, "spec": spec.to_dict(), "machine": machine_info()})
    for ns in spec.nodes:
        recorder.log_json(f"/nodes/{ns.name}/info", {
            "name": ns.name, "pid": pids.get(ns.name, 0), "class": ns.class_path, "target_hz": ns.rate_hz,
            "inputs": {p: i.topic for p, i in ns.inputs.items()}, "outputs": ns.outputs,
            "budget": {"min_rate_hz": ns.min_rate_hz, "compute_p99_ms": ns.compute_p99_ms,
                       "latency_p99_ms": ns.latency_p99_ms, "arrival_latency_p99_ms": ns.arrival_latency_p99_ms,
                       "max_deadline_miss_fraction": spec.max_deadline_miss_fraction}})
