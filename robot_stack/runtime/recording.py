"""Writes a process set's run into one Rerun recording (`.rrd`), off every control loop.

Entity paths:

    /launch/config                         the resolved launch spec and mode (JSON, static)
    /launch/events                         launcher events (start, node died/hung, stop)
    /nodes/<node>/info                     pid, class, target rate, ports, budgets (JSON, static)
    /nodes/<node>/timing/{compute_ms, period_ms, lateness_ms, deadline_miss, cpu_ms, loop_cpu_ms}
    /nodes/<node>/inputs/<topic>/{age_ms, latency_ms, stale, rejected}
                                           age every tick; latency = age when a message is first seen;
                                           rejected = messages refused so far (malformed, wrong
                                           version or schema, non-finite, old)
    /nodes/<node>/inputs/<topic>/arrival_latency_ms
                                           inputs with record_arrival: arrival - source wall stamp
    /nodes/<node>/inputs/<topic>/{accepted, dropped_unread}
                                           good messages taken, samples pushed out unread (so far)
    /nodes/<node>/outputs/<topic>/published messages published so far
    /nodes/<node>/faults/<topic>/<counter> injected faults so far (one point per batch): sent,
                                           dropped, delayed, reordered, duplicated, corrupted
    /nodes/<node>/scalars/<name>           the node's own scalars
    /nodes/<node>/errors                   warnings and errors with tracebacks (TextLog)
    /nodes/<node>/summary                  final counters (JSON): ticks, misses, rejected, stale

Timelines: `sim_time` (the set's clock) and `wall_time` (seconds since the common start).

Scenes: a node class may name a scene logger (`RECORDING_SCENE = "package.module:Class"`,
built with the launch spec's dict): it gets the display frames of every node
(`NodeRunner.set_display`, at `[recording] display_rate_hz` of configs/recording.toml), logs
its static parts once and its frames on each flush under its own entity paths (e.g. /scene,
/plans, /learning), and may give the recording's default blueprint. Its methods:
`log_static(rec)`, `add(node, frames)`, `flush(rec)`, `blueprint()` (a `rerun.blueprint.Blueprint`
or None). The runtime knows no robot: everything robot-specific is in the scene logger.

On close the file is compacted (`rerun rrd optimize`: few large chunks per entity, so
`rerun rrd stats` reports no excess) unless `[recording] compact = false`.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.runtime.telemetry import TelemetryBatch

APPLICATION_ID = "robot_stack"
COMPACT_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class RecordingSettings:
    """The [recording] table of configs/recording.toml (defaults if the file or a key is absent)."""

    display_rate_hz: float = 40.0     # 3D scene frames per second of sim time; 0: none
    compact: bool = True              # `rerun rrd optimize` the file on close
    flush_period_s: float = 0.5       # the launcher writes pending telemetry to the file this often

    @classmethod
    def load(cls, path: str | Path | None = None) -> RecordingSettings:
        p = Path(path) if path is not None else repo_configs_dir() / "recording.toml"
        if not p.is_file():
            return cls()
        t = Config.load(p).table("recording", {})
        d = cls()
        return cls(display_rate_hz=t.number("display_rate_hz", d.display_rate_hz, min=0.0),
                   compact=t.get("compact", d.compact, type=bool),
                   flush_period_s=t.positive("flush_period_s", d.flush_period_s))


def scene_class_paths(node_classes: list[type]) -> list[str]:
    """The distinct `RECORDING_SCENE` class paths the node classes name, in order."""
    out: list[str] = []
    for cls in node_classes:
        path = getattr(cls, "RECORDING_SCENE", None)
        if isinstance(path, str) and path not in out:
            out.append(path)
    return out


def rerun_cli() -> str | None:
    """The `rerun` executable beside this Python (rerun-sdk's CLI), else on PATH; None if absent."""
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.is_file() else shutil.which("rerun")


def compact_recording(path: str | Path) -> str | None:
    """Rewrite `path` with `rerun rrd optimize` (the object-store profile: chunks of up to 64 Ki
    rows and 2 MiB, the target `rerun rrd stats` checks against); None if done,
    else why not (no CLI, or it failed: the file is then left as it was)."""
    cli = rerun_cli()
    if cli is None:
        return "no rerun CLI"
    p = Path(path)
    tmp = p.with_name(p.name + ".compact")
    try:
        res = subprocess.run([cli, "rrd", "optimize", "--profile", "object-store", str(p), "-o", str(tmp)],
                             check=False, capture_output=True, text=True, timeout=COMPACT_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        tmp.unlink(missing_ok=True)
        return f"rerun rrd optimize failed: {exc}"
    if res.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        return f"rerun rrd optimize failed: {res.stderr.strip()[-500:]}"
    os.replace(tmp, p)
    return None


class Recorder:
    """Accumulates telemetry batches and writes them with `send_columns` on `flush()`."""

    def __init__(self, path: str, recording_id: str, settings: RecordingSettings | None = None) -> None:
        import rerun as rr

        self._rr = rr
        self.path = path
        self.recording_id = recording_id
        self.settings = settings or RecordingSettings.load()
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self._rec.save(path)
        self._pending: dict[str, list[TelemetryBatch]] = defaultdict(list)
        self.counters: dict[str, dict[str, float]] = {}
        self.scenes: list = []
        self.compaction: str | None = None   # after close: None (compacted), or why not

    def attach_scenes(self, spec_dict: dict, class_paths: list[str]) -> None:
        """Build the scene loggers `class_paths` names (see the module docstring) for the launch
        spec, log their static parts and the first blueprint one gives. A scene that fails to
        build is logged to /launch/events and left out."""
        import importlib
        import traceback

        if self.settings.display_rate_hz <= 0:
            return
        blueprint = None
        for path in class_paths:
            module, _, name = path.partition(":")
            try:
                scene = getattr(importlib.import_module(module), name)(spec_dict)
                scene.log_static(self._rec)
            except Exception:  # noqa: BLE001 (a scene's failure must not lose the run's recording)
                self.event("/launch/events", "WARN", f"scene {path} left out:\n{traceback.format_exc()}")
                continue
            self.scenes.append(scene)
            if blueprint is None:
                blueprint = scene.blueprint()
        if blueprint is not None:
            self._rec.send_blueprint(blueprint, make_active=True, make_default=True)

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
        if batch.frames:
            for scene in self.scenes:
                scene.add(batch.node, batch.frames)

    def flush(self) -> None:
        """Write every pending batch (one send_columns per column and node), then the scenes' frames."""
        rr = self._rr
        pending, self._pending = self._pending, defaultdict(list)
        for scene in self.scenes:
            scene.flush(self._rec)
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
                # and what was injected, published, taken and pushed out unread
                for key in sorted(k for k in same[-1].counters if k.startswith("fault/")
                                  or k.endswith(("/accepted", "/dropped_unread", "/published"))):
                    total = np.array([b.counters.get(key, 0.0) for b in same if b.rows.shape[0]], dtype=float)
                    if key.startswith("fault/"):
                        entity = f"{base}/faults/{key[len('fault/'):]}"
                    elif key.startswith("out/"):
                        entity = f"{base}/outputs/{key[len('out/'):]}"
                    else:
                        entity = f"{base}/inputs/{key[len('in/'):]}"
                    send(entity, total, t=ends[:, 0], wall=ends[:, 1])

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
        if self.settings.compact:
            self.compaction = compact_recording(self.path)
