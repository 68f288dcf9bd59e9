"""`robot-stack demo`: the door scenario with the multi-task controller as four processes in
real time (configs/launch/b1_z1_door.toml), recorded, with the budget report and the
door-angle tracking summary.

On a fresh checkout the multi-task model is trained first (its training tasks collected under
the nominal MPC in lockstep, with progress output, then cached in out/models/b1_z1_door), and
the OCP's generated code compiled once (cached).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from robot_stack.scenarios import RunOptions, scenario

DEMO_CONTROLLER = "multitask"


def run_door_demo(duration_s: float | None = None, record_path: str | None = None) -> int:
    """One real-time run of the door node set (duration: the scenario config's by default),
    recorded to `record_path` (default: a temporary .rrd); prints the inspect report and the
    tracking summary. Exit code 0 when every budget is met and the robot stood, else 1."""
    if duration_s is not None and not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    if record_path is None:
        record_path = str(Path(tempfile.gettempdir()) / "robot_stack_demo.rrd")
    s = scenario("b1_z1_door").run(RunOptions(controller=DEMO_CONTROLLER, mode="realtime", duration_s=duration_s,
                                            record=record_path)).summary
    print(format_summary(s))
    return 0 if s["budgets_met"] and not s["fell"] else 1


def format_summary(s: dict) -> str:
    """The door-angle tracking lines of a run summary (the scenario's summary with the process set's fields)."""
    rate, p99 = s["rate_hz"], s["compute_ms_p99"]
    miss = s["deadline_miss_fraction"]
    lines = [
        f"door demo: {s['controller']} MPC on {s['task']}, {s['duration_s']:.1f} s in real time, "
        f"{len(set(s['pids'].values()))} processes",
        f"  door angle: final {s['final_angle_deg']:.1f} deg (desired {s['desired_final_angle_deg']:.1f}), "
        f"tracking RMSE {s['tracking_rmse_deg']:.2f} deg, max {s['max_angle_deg']:.1f} deg",
        f"  robot: base height within {1000 * s['base_height_error_max']:.1f} mm of its start, fell: {s['fell']}; "
        f"K at the end {[round(k, 2) for k in s['k_final']]}",
        "  " + ", ".join(f"{n} {rate[n]:.1f} Hz (p99 {p99[n]:.2f} ms, misses {100 * miss[n]:.2f} %)" for n in rate),
        f"  budgets met: {s['budgets_met']}" + ("" if s["budgets_met"] else f" ({'; '.join(s['missed_checks'])})"),
        f"  recording: {s['recording']}  (view: rerun {s['recording']}; report: robot-stack inspect {s['recording']})",
        f"  plots: {', '.join(s['plots'])}",
    ]
    return "\n".join(lines)
