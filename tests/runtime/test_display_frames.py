"""Display frames: carried by telemetry batches, taken at the display rate after publishing."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

from robot_stack.runtime.telemetry import DisplayFrame, TelemetryBatch


def test_batch_with_frames_round_trips_and_old_batches_decode():
    rows = np.arange(6, dtype=float).reshape(2, 3)
    frames = [DisplayFrame(0.025, 1.5, {"q": np.arange(4.0), "m": np.ones((2, 3))}), DisplayFrame(0.05, 1.6, {})]
    back = TelemetryBatch.from_bytes(TelemetryBatch("n", ["t_s", "wall_s", "x"], rows, {"ticks": 2}, frames).to_bytes())
    np.testing.assert_array_equal(back.rows, rows)
    assert [(f.t_s, f.wall_s) for f in back.frames] == [(0.025, 1.5), (0.05, 1.6)]
    np.testing.assert_array_equal(back.frames[0].fields["q"], np.arange(4.0))
    assert back.frames[0].fields["m"].shape == (2, 3)
    plain = TelemetryBatch.from_bytes(TelemetryBatch("n", ["t_s"], rows[:, :1], {}).to_bytes())
    assert plain.frames == [] and plain.rows.shape == (2, 1)
    with pytest.raises(ValueError):
        TelemetryBatch.from_bytes(TelemetryBatch("n", ["t_s"], rows[:, :1], {}, frames).to_bytes()[:-8])


class _Shown:
    INPUTS: ClassVar[dict] = {}
    OUTPUTS: ClassVar[dict] = {}

    def __init__(self) -> None:
        self.k = 0

    def step(self, t, inputs):
        self.k += 1
        return {}

    def display(self, t):
        return {"k": np.array([self.k])}


def test_runner_takes_frames_at_the_display_rate():
    from robot_stack.runtime.launch_config import NodeSpec
    from robot_stack.runtime.node_runner import NodeRunner

    spec = NodeSpec(name="shown", class_path="x:_Shown", rate_hz=400.0, offset_s=0.0, cpus=(), inputs={},
                    outputs={}, stamp_from=None, params={}, seed=0, min_rate_hz=0.0, compute_p99_ms=None,
                    latency_p99_ms={})
    runner = NodeRunner(spec, _Shown(), 10000)
    runner.set_display(40.0)
    for k in range(400):
        t = k / 400.0
        runner.tick(t, t, t)
        runner.after_publish(t)
        runner.record(t, 10.0 + t, 0.0, 0.0025, 0.0, False)
    frames = runner.take_batch().frames
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(40) / 40.0, atol=1e-12)
    np.testing.assert_allclose([f.wall_s for f in frames], 10.0 + np.arange(40) / 40.0, atol=1e-12)
    assert [int(f.fields["k"][0]) for f in frames] == [1 + 10 * i for i in range(40)]


def test_inspect_reads_a_plain_and_a_compacted_recording_alike(tmp_path, monkeypatch):
    """A recording as the recorder wrote it before scenes and compaction (no scene, not
    compacted) and one compacted on close give the same report."""
    from robot_stack.config import repo_configs_dir
    from robot_stack.runtime import recording
    from robot_stack.runtime.inspect_recording import inspect_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.lockstep import run_lockstep

    spec = load_launch_config(repo_configs_dir() / "launch" / "demo.toml")
    reports = []
    for compact in (False, True):
        monkeypatch.setattr(recording.RecordingSettings, "load",
                            classmethod(lambda cls, path=None, c=compact: cls(compact=c)))
        path = tmp_path / f"demo_{compact}.rrd"
        run_lockstep(spec, 1.0, str(path))
        report = inspect_recording(path)
        # what does not depend on this machine's speed (compute times are measured anew)
        reports.append([(n["name"], n["ticks"], n["rate_hz"], n["deadline_misses"], n["exit_code"],
                         [(i["topic"], i["latency_ms"], i["stale_ticks"], i["rejected"]) for i in n["inputs"]],
                         [c["check"] for c in n["checks"]]) for n in report["nodes"]])
    assert reports[0] and all(n[1] > 0 for n in reports[0]) and reports[0] == reports[1]
