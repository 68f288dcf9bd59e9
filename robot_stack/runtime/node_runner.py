"""One node's tick, identical in every mode: newest inputs -> ages/staleness -> step -> encoded outputs.

The runner owns no clock and no transport. The caller hands it payloads as they
arrive (`offer`), calls `tick(t, now_s)` at the tick time, publishes what it returns,
then `record(...)` the tick's timing. Columns it records per tick:

    t_s, wall_s, compute_ms, period_ms, lateness_ms, deadline_miss, cpu_ms, loop_cpu_ms,
    in/<topic>/age_ms, in/<topic>/fresh, in/<topic>/stale,  scalar/<name>
    in/<topic>/arrival_ms   (inputs with record_arrival: arrival - source wall stamp of a
                             message at the tick that first uses it, NaN otherwise)

Display frames (`set_display`): a node with a `display(t) -> dict[str, array] | None`
method is asked for one at the first tick at or after each display instant (every tick if
its class sets `DISPLAY_EVERY_TICK = True`), once the tick's outputs are published and
before its `after_publish` hook; the frame goes to the recorder with the next telemetry
batch. It reads the node's state and must not change it.
"""

from __future__ import annotations

import math
import traceback
from typing import Any

import numpy as np

from robot_stack.runtime.launch_config import NodeSpec
from robot_stack.runtime.messages import (Message, MessageError, UnknownVersion, WrongSchema, decode,
                                          encode, nonfinite)
from robot_stack.runtime.telemetry import DisplayFrame, TelemetryBatch, TelemetryBuffer

# cpu_ms: the CPU time the node's thread itself spent in the tick (compute_ms minus the time
# it was preempted or stalled off the CPU); loop_cpu_ms: the thread's CPU time over the whole
# loop since the previous tick's end (its wake-up, taking and waiting for inputs, decoding,
# the tick, telemetry and heartbeats: what the node costs its core per period; for the
# 400 Hz nodes a few tenths of a ms above cpu_ms); NaN where not measured.
TIMING_COLUMNS = ["t_s", "wall_s", "compute_ms", "period_ms", "lateness_ms", "deadline_miss", "cpu_ms", "loop_cpu_ms"]


STALE_REPORT_PERIOD_S = 1.0   # node time between two stale-input WARNs of one input
# A message whose seq is at most this many below the held one's is a late, copied or reordered
# message of the same publisher, old whatever its stamp; further below with a newer stamp, it
# is from a restarted publisher (its seq counts from 0 again).
OVERTAKEN_SPAN = 64


class NodeRunner:
    """Wraps a node instance with its spec: decodes inputs, steps, encodes outputs, fills telemetry."""

    def __init__(self, spec: NodeSpec, node: Any, telemetry_capacity: int) -> None:
        self.spec = spec
        self.node = node
        hook = getattr(node, "after_publish", None)
        self._after_publish = hook if callable(hook) else None
        cls = type(node)
        self._in_schema = {p: cls.INPUTS[p] for p in spec.inputs}
        self._out_schema = {p: cls.OUTPUTS[p] for p in spec.outputs}
        self._latest: dict[str, Message | None] = {p: None for p in spec.inputs}
        self._last_seen_seq: dict[str, int] = {p: -1 for p in spec.inputs}
        self._was_stale: dict[str, bool] = {p: False for p in spec.inputs}
        # stale-input reports: at most one WARN per input per STALE_REPORT_PERIOD_S of node time
        self._stale_reported_t: dict[str, float] = {p: -math.inf for p in spec.inputs}
        self._stale_unreported: dict[str, int] = {p: 0 for p in spec.inputs}
        self._episode_reported: dict[str, bool] = {p: False for p in spec.inputs}
        self._out_seq: dict[str, int] = {p: 0 for p in spec.outputs}
        self._ages = {p: math.nan for p in spec.inputs}
        self._fresh = {p: 0.0 for p in spec.inputs}
        self._stale = {p: 0.0 for p in spec.inputs}
        self._arrival_ms = {p: math.nan for p in spec.inputs}
        self._latest_arrival: dict[str, float] = {p: math.nan for p in spec.inputs}
        self.counters: dict[str, float] = {"ticks": 0, "deadline_misses": 0, "skipped_ticks": 0, "errors": 0}
        for p, inp in spec.inputs.items():
            for what in ("accepted", "rejected_malformed", "rejected_version", "rejected_schema",
                         "rejected_nonfinite", "rejected_old", "stale_ticks"):
                self.counters[f"in/{inp.topic}/{what}"] = 0
        self._checks_finite = {p: bool(self._in_schema[p].finite) for p in spec.inputs}
        for topic in spec.outputs.values():
            self.counters[f"out/{topic}/published"] = 0
        scalars = getattr(node, "scalars", None)
        self._scalar_names = sorted(scalars()) if callable(scalars) else []
        columns = list(TIMING_COLUMNS)
        for inp in spec.inputs.values():
            columns += [f"in/{inp.topic}/age_ms", f"in/{inp.topic}/fresh", f"in/{inp.topic}/stale"]
        columns += [f"in/{i.topic}/arrival_ms" for i in spec.inputs.values() if i.record_arrival]
        columns += [f"scalar/{n}" for n in self._scalar_names]
        self.telemetry = TelemetryBuffer(spec.name, columns, telemetry_capacity)
        self._col = self.telemetry.index
        self._in_cols = [(p, self._col[f"in/{i.topic}/age_ms"], self._col[f"in/{i.topic}/fresh"],
                          self._col[f"in/{i.topic}/stale"]) for p, i in spec.inputs.items()]
        self._arrival_cols = [(p, self._col[f"in/{i.topic}/arrival_ms"]) for p, i in spec.inputs.items()
                              if i.record_arrival]
        self._scalar_cols = [(n, self._col[f"scalar/{n}"]) for n in self._scalar_names]
        self.events: list[tuple[str, str]] = []  # (level, text), drained by the caller
        self.last_outputs_seq: dict[str, int] = {}
        display = getattr(node, "display", None)
        self._display = display if callable(display) else None
        self._display_every_tick = bool(getattr(cls, "DISPLAY_EVERY_TICK", False))
        self._display_period = 0.0       # s; 0: no display frames
        self._next_display = 0.0

    def set_display(self, rate_hz: float) -> None:
        """Ask the node for display frames at `rate_hz` of sim time (0: never)."""
        self._display_period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self._next_display = 0.0

    def _capture_display(self, t: float) -> None:
        if self._display is None or not self._display_period:
            return
        if not self._display_every_tick and t < self._next_display - 1e-9:
            return
        self._next_display = (math.floor(t / self._display_period + 1e-6) + 1) * self._display_period
        try:
            fields = self._display(t)
            frame = DisplayFrame(t, math.nan, {k: np.array(v, dtype=float) for k, v in (fields or {}).items()})
        except Exception:  # noqa: BLE001 (a display bug must not stop the node: no more frames from it)
            self._display = None
            self.events.append(("WARN", (f"node {self.spec.name}: display raised at t={t:.6f}; no more display "
                                         f"frames:\n{traceback.format_exc()}")))
            return
        if frame.fields:
            self.telemetry.frames.append(frame)   # its wall time is the tick's, set by `record`

    # -- inputs ---------------------------------------------------------------
    def offer(self, port: str, payload: bytes, arrival_wall_s: float = math.nan) -> bool:
        """Decode a payload for `port`; a bad one is counted and dropped (returns False), and the
        input keeps its newest good message: malformed, wrong version or schema, a NaN / inf in
        a field its schema declares finite (`nonfinite`), or `old`: its seq is not above the
        held message's and either its source stamp is not above it either or its seq is at most
        OVERTAKEN_SPAN below (a copy of it, or a late or reordered one; a restarted publisher's
        seq starts again but its stamps do not). Stamps alone do not order one publisher's
        messages: a newer message may carry an older source stamp, e.g. a command computed on a
        fresh estimate after one stamped with its own tick time (its estimate stale), so the
        older command, overtaken, has the newer stamp. (A publisher restarted within its first
        OVERTAKEN_SPAN messages is taken once its seq passes the held one's, or at once after
        `forget`, which follows the launcher's declaring it failed.) Good ones are counted in
        in/TOPIC/accepted.

        `arrival_wall_s`: when it arrived (time.monotonic), for inputs that record arrival.
        """
        topic = self.spec.inputs[port].topic
        try:
            msg = decode(self._in_schema[port], payload)
        except UnknownVersion:
            self.counters[f"in/{topic}/rejected_version"] += 1
            return False
        except WrongSchema:
            self.counters[f"in/{topic}/rejected_schema"] += 1
            return False
        except MessageError:
            self.counters[f"in/{topic}/rejected_malformed"] += 1
            return False
        if self._checks_finite[port] and nonfinite(msg):
            self.counters[f"in/{topic}/rejected_nonfinite"] += 1
            return False
        prev = self._latest[port]
        if prev is not None and msg.seq <= prev.seq and (msg.stamp_s <= prev.stamp_s
                                                         or prev.seq - msg.seq <= OVERTAKEN_SPAN):
            self.counters[f"in/{topic}/rejected_old"] += 1
            return False
        self.counters[f"in/{topic}/accepted"] += 1
        self._latest[port] = msg
        self._latest_arrival[port] = arrival_wall_s
        return True

    def forget(self, topics) -> None:
        """Drop the newest message of every input on one of `topics` (their publisher failed):
        the next tick sees no such input (the node's fallback) until a new message arrives."""
        for port, inp in self.spec.inputs.items():
            if inp.topic in topics:
                self._latest[port] = None

    def wall_age(self, port: str, wall_now: float) -> float:
        """wall_now minus the wall stamp of the source data of the newest message on `port` [s]; inf if none."""
        msg = self._latest[port]
        return math.inf if msg is None else wall_now - msg.wall_stamp_s

    def latest_seq(self, port: str) -> int:
        msg = self._latest[port]
        return -1 if msg is None else msg.seq

    # -- tick -------------------------------------------------------------------
    def after_publish(self, t: float) -> None:
        """The node's optional `after_publish(t)` (see robot_stack.runtime.node); exceptions
        are counted, logged and propagate as in `tick`. A display frame due at this tick is taken
        first (see the module docstring)."""
        hook = self._after_publish
        try:
            self._capture_display(t)
            if hook is None:
                return
            hook(t)
        except Exception:
            self.counters["errors"] += 1
            self.events.append(("ERROR", f"node {self.spec.name} raised in after_publish at t={t:.6f}:\n"
                                         f"{traceback.format_exc()}"))
            raise

    def tick(self, t: float, now_s: float, wall_now: float) -> list[tuple[str, bytes]]:
        """Step the node at tick time `t`; `now_s` is the clock reading inputs are aged against.

        Returns (topic, payload) pairs to publish. Exceptions from the node propagate
        after being counted and logged as an error event with the traceback.
        """
        fresh: dict[str, Message] = {}
        for port, inp in self.spec.inputs.items():
            msg = self._latest[port]
            if msg is None:
                self._ages[port] = math.nan
                self._fresh[port] = 0.0
                stale = True
            else:
                age = now_s - msg.stamp_s
                self._ages[port] = age * 1e3
                self._fresh[port] = 1.0 if msg.seq != self._last_seen_seq[port] else 0.0
                self._arrival_ms[port] = ((self._latest_arrival[port] - msg.wall_stamp_s) * 1e3
                                          if self._fresh[port] else math.nan)
                self._last_seen_seq[port] = msg.seq
                stale = age > inp.max_age_s
                if not stale:
                    fresh[port] = msg
            self._stale[port] = 1.0 if stale else 0.0
            if stale:
                self.counters[f"in/{inp.topic}/stale_ticks"] += 1
                if not self._was_stale[port] and msg is not None:
                    self._report_stale(port, inp, t)
            elif self._was_stale[port] and self._episode_reported[port]:
                self.events.append(("INFO", f"input {port} ({inp.topic}) fresh again at t={t:.6f}"))
            self._was_stale[port] = stale if msg is not None else False
        try:
            return self._publish(t, wall_now, fresh, self.node.step(t, fresh))
        except Exception:
            self.counters["errors"] += 1
            self.events.append(("ERROR", f"node {self.spec.name} raised at t={t:.6f}:\n{traceback.format_exc()}"))
            raise

    def _report_stale(self, port: str, inp, t: float) -> None:
        """A WARN for the start of a stale episode, at most one per input per
        STALE_REPORT_PERIOD_S (a busy host can toggle an input hundreds of times a second: each
        event costs the node a put and the launcher a log entry); the episodes in between are
        counted in the next report, and every stale tick in the input's stale_ticks counter."""
        if t - self._stale_reported_t[port] < STALE_REPORT_PERIOD_S:
            self._stale_unreported[port] += 1
            self._episode_reported[port] = False
            return
        more = self._stale_unreported[port]
        self.events.append(("WARN", f"input {port} ({inp.topic}) stale at t={t:.6f}: age {self._ages[port]:.3f} ms > "
                                    f"{inp.max_age_s * 1e3:.3f} ms; fallback"
                                    + (f" ({more} more stale episodes since the last report)" if more else "")))
        self._stale_reported_t[port] = t
        self._stale_unreported[port] = 0
        self._episode_reported[port] = True

    def _publish(self, t: float, wall_now: float, fresh: dict[str, Message],
                 outputs: dict | None) -> list[tuple[str, bytes]]:
        """Sequence, stamp and encode the step's outputs (ValueError for an unknown port or a bad shape)."""
        if outputs is None:
            return []
        source = fresh.get(self.spec.stamp_from) if self.spec.stamp_from else None
        stamp, wall_stamp = (source.stamp_s, source.wall_stamp_s) if source is not None else (t, wall_now)
        published = []
        for port, data in outputs.items():
            if port not in self._out_schema:
                if port in type(self.node).OUTPUTS:
                    continue  # declared by the class but not wired in this config
                raise ValueError(f"node {self.spec.name}: step returned unknown output port {port!r}")
            seq = self._out_seq[port]
            topic = self.spec.outputs[port]
            published.append((topic, encode(self._out_schema[port], seq, stamp, wall_stamp, data)))
            self._out_seq[port] = seq + 1
            self.last_outputs_seq[topic] = seq
            self.counters[f"out/{topic}/published"] += 1
        return published

    def record(self, t: float, wall_s: float, compute_s: float, period_s: float, lateness_s: float,
               miss: bool, cpu_s: float = math.nan, loop_cpu_s: float = math.nan) -> TelemetryBatch | None:
        """Append this tick's row (times in s; cpu_s the thread's own CPU time in the tick,
        loop_cpu_s in the whole loop since the previous tick ended); returns a batch when the
        buffer is full (ship it)."""
        self.counters["ticks"] += 1
        if miss:
            self.counters["deadline_misses"] += 1
        row = self.telemetry.row()
        row[0] = t
        row[1] = wall_s
        row[2] = compute_s * 1e3
        row[3] = period_s * 1e3
        row[4] = lateness_s * 1e3
        row[5] = 1.0 if miss else 0.0
        row[6] = cpu_s * 1e3
        row[7] = loop_cpu_s * 1e3
        for port, i_age, i_fresh, i_stale in self._in_cols:
            row[i_age] = self._ages[port]
            row[i_fresh] = self._fresh[port]
            row[i_stale] = self._stale[port]
        for port, i in self._arrival_cols:
            row[i] = self._arrival_ms[port]
        if self._scalar_cols:
            values = self.node.scalars()
            for name, i in self._scalar_cols:
                row[i] = float(values.get(name, np.nan))
        self.telemetry.commit()
        frames = self.telemetry.frames
        if frames and math.isnan(frames[-1].wall_s):
            frames[-1].wall_s = wall_s
        if self.telemetry.full():
            return self.take_batch()
        return None

    def set_telemetry_capacity(self, rows: int) -> None:
        """Rows per shipped batch (the buffer is emptied)."""
        frames = self.telemetry.frames
        self.telemetry = TelemetryBuffer(self.spec.name, self.telemetry.columns, rows)
        self.telemetry.frames = frames

    def take_batch_template(self) -> TelemetryBatch:
        """An empty batch with this node's columns and counters (to size messages)."""
        return TelemetryBatch(self.spec.name, self.telemetry.columns,
                              np.zeros((0, len(self.telemetry.columns))), dict(self.counters))

    def take_batch(self) -> TelemetryBatch | None:
        return self.telemetry.take(self.counters)

    def drain_events(self) -> list[tuple[str, str]]:
        ev, self.events = self.events, []
        return ev
