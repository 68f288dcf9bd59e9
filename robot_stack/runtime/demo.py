"""The default demo: the four-process cart-pole set in real time, recorded, then inspected."""

from __future__ import annotations

import tempfile
from pathlib import Path

from robot_stack.config import repo_configs_dir

DEMO_CONFIG = "launch/demo.toml"


def run_demo(duration_s: float | None = None, record_path: str | None = None) -> int:
    """Launch configs/launch/demo.toml in real time for `duration_s` (default: the config's), record to
    `record_path` (default: a temporary .rrd), print the inspect report; the exit code is the
    launcher's if it failed, else the verdict's (0 = every budget met)."""
    from robot_stack.runtime.inspect_recording import format_report, inspect_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.launcher import launch

    spec = load_launch_config(repo_configs_dir() / DEMO_CONFIG)
    if duration_s is not None and not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    if record_path is None:
        record_path = str(Path(tempfile.gettempdir()) / "robot_stack_demo.rrd")
    result = launch(spec, "realtime", duration_s or spec.duration_s, record_path,
                    announce=lambda s: print(s, flush=True))
    report = inspect_recording(record_path)
    print(format_report(report))
    print(f"recording: {record_path}  (view: rerun {record_path})")
    if result.exit_code != 0:
        return result.exit_code
    return 0 if report["budgets_met"] else 1
