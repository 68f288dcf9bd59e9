"""Writes a process set's run into one Rerun recording (`.rrd`), off every control loop.

Entity paths:

    /launch/config                         the resolved launch spec and mode (JSON, static)
    /launch/events                         launcher events (start, node died/hung, stop)
    /nodes/<node>/info                     pid, class, target rate, ports, budgets (JSON, static)
    /nodes/<node>/timing/{compute_ms, period_ms, lateness_ms, deadline_miss, cpu_ms, loop_cpu_ms}
    /nodes/<node>/inputs/<topic>/{age_ms, latency_ms, stale, rejected}
                                           age every tick; latency = age when a message is first seen;
                                           rejected = malformed/wrong-version messages so far
    /nodes/<node>/inputs/<topic>/arrival_latency_ms
                                           inputs with record_arrival: arrival - source wall stamp
    /nodes/<node>/scalars/<name>           the node's own scalars
    /nodes/<node>/errors                   warnings and errors with tracebacks (TextLog)
    /nodes/<node>/summary                  final counters (JSON): ticks, misses, rejected, stale

Timelines: `sim_time` (the set's clock) and `wall_time` (seconds since the common start).
"""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np

from robot_stack.runtime.telemetry import TelemetryBatch

APPLICATION_ID = "robot_stack"


class Recorder:
    """Accumulates telemetry batches and writes them with `send_columns` on `flush()`."""

    def __init__(self, path: str, recording_id: str) -> None:
        import rerun as rr

        self._rr = rr
        self.path = path
        self.recording_id = recording_id
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self._rec.save(path)
        self._pending: dict[str, list[TelemetryBatch]] = defaultdict(list)
        self.counters: dict[str, dict[str, float]] = {}

    def log_json(self, entity: str, obj: object) -> None:
        self._rec.log(entity, self._rr.TextDocument(json.dumps(obj, indent=1), media_type="text/plain"),
                      static=True)

    def event(self, entity: str, level: str, text: str, wall_s: float | None = None) -> None:
        if wall_s is not None:
            self._rec.set_time("wall_time", duration=max(wall_s, 0.0))
        self._rec.log(entity, self._rr.TextLog(text, level=level))

    def add(self, batch: TelemetryBatch) -> None:
        self._pending[batch.node].append(batch)
        self.counters[batch.node] = batch.counters

    def flush(self) -> None:
        """Write every pending batch (one send_columns per column and node)."""
        rr = self._rr
        pending, self._pending = self._pending, defaultdict(list)
        for node, batches in pending.items():
            columns = batches[-1].columns
            same = [b for b in batches if b.columns == columns]
            rows = np.concatenate([b.rows for b in same], axis=0)
            col = {c: rows[:, i] for i, c in enumerate(columns)}
            t, wall = col["t_s"], col["wall_s"]

            def send(entity: str, values: np.ndarray, mask: np.ndarray | None = None, t: np.ndarray = t,
                     wall: np.ndarray = wall) -> None:
                if mask is None:
                    mask = np.isfinite(values)
                if not mask.any():
                    return
                self._rec.send_columns(
                    entity,
                    indexes=[rr.TimeColumn("sim_time", duration=t[mask]),
                             rr.TimeColumn("wall_time", duration=wall[mask])],
                    columns=rr.Scalars.columns(scalars=values[mask]))

            base = f"/nodes/{node}"
            for name in ("compute_ms", "period_ms", "lateness_ms", "deadline_miss", "cpu_ms", "loop_cpu_ms"):
                if name in col:
                    send(f"{base}/timing/{name}", col[name])
            for c in columns:
                if c.startswith("in/") and c.endswith("/age_ms"):
                    topic = c[3:-len("/age_ms")]
                    age = col[c]
                    send(f"{base}/inputs/{topic}/age_ms", age)
                    send(f"{base}/inputs/{topic}/latency_ms", age, (col[f"in/{topic}/fresh"] > 0) & np.isfinite(age))
                    send(f"{base}/inputs/{topic}/stale", col[f"in/{topic}/stale"])
                    if f"in/{topic}/arrival_ms" in col:
                        send(f"{base}/inputs/{topic}/arrival_latency_ms", col[f"in/{topic}/arrival_ms"])
                elif c.startswith("scalar/"):
                    send(f"{base}/scalars/{c[len('scalar/'):]}", col[c])
            # Cumulative counters, one point per batch (at its last row): rejected messages per input.
            ends = np.array([[b.rows[-1, 0], b.rows[-1, 1]] for b in same if b.rows.shape[0]])
            if ends.size:
                topics = {k.split("/rejected_")[0][3:] for k in same[-1].counters if "/rejected_" in k}
                for topic in sorted(topics):
                    total = np.array([sum(v for k, v in b.counters.items() if k.startswith(f"in/{topic}/rejected_"))
                                      for b in same if b.rows.shape[0]], dtype=float)
                    send(f"{base}/inputs/{topic}/rejected", total, t=ends[:, 0], wall=ends[:, 1])

    def close(self, summaries: dict[str, dict] | None = None) -> None:
        """Flush, write the per-node summaries, and finish the file."""
        self.flush()
        for node, counters in self.counters.items():
            summary = dict(counters)
            if summaries and node in summaries:
                summary.update(summaries[node])
            self.log_json(f"/nodes/{node}/summary", summary)
        for node, extra in (summaries or {}).items():
            if node not in self.counters:
                self.log_json(f"/nodes/{node}/summary", extra)
        self._rec.flush()
        self._rec.disconnect()
