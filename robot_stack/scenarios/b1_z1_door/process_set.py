"""`robot-stack run b1_z1_door --mode realtime` (and `--mode lockstep --record PATH`): the node
set of configs/launch/b1_z1_door.toml, judged from its recording (b1_z1_load's process_set
with the door's launch config and scalars).

The door's LoopResult comes from the MPC node's scalars (measured alpha, alpha_dot, their
references, f_ee, K, y, z, e(z; K), RTI time; one row per MPC tick at the stamp of the state
the plan started from) and the plant's (true angle `object_0`, base height, disturbance).
The grasp error |tool point - handle| needs the true robot posture, which the recording does
not hold: NaN here (the lockstep loop reports it).
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.scenarios.b1_z1_door.closed_loop import LoopResult
from robot_stack.scenarios.b1_z1_load.process_set import _series, run_process_set as _run_load_style

LAUNCH_PATH = repo_configs_dir() / "launch" / "b1_z1_door.toml"


def result_from_recording(data) -> LoopResult:
    """The door run's LoopResult from a recording's MPC / plant / WBC scalars."""
    col = {name.rsplit("/", 1)[1]: None for name in data.scalars if name.startswith("/nodes/mpc/scalars/")}
    for name in col:
        col[name] = _series(data, "mpc", name)[1]
    ok = np.isfinite(col["rti_ms"])       # rows before the first plan hold NaN
    col = {k: v[ok] for k, v in col.items()}
    t = col["state_t"]
    n_k = sum(1 for k in col if k.startswith("k_"))
    t_plant, base_z = _series(data, "plant", "base_z")
    _, alpha_true = _series(data, "plant", "object_0")
    _, dist = _series(data, "plant", "disturbance")
    fallbacks = _series(data, "wbc", "fallback_ticks")[1]
    return LoopResult(
        t=t, alpha=col["alpha"], alpha_dot=col["alpha_dot"], alpha_true=np.interp(t, t_plant, alpha_true),
        alpha_des=col["alpha_des"], alpha_dot_des=col["alpha_dot_des"],
        f_ee=np.stack([col[f"f_ee_{a}"] for a in "xyz"], axis=1),
        base_height=base_z, base_height0=float(base_z[0]),
        k=np.stack([col[f"k_{i}"] for i in range(n_k)], axis=1), y=col["error_y"],
        z=np.stack([col[k] for k in sorted(c for c in col if c.startswith("error_z"))], axis=1),
        e_pred=col["e_pred"], rti_ms=col["rti_ms"], grasp_error=np.full(t.size, np.nan),
        disturbance=np.interp(t, t_plant, dist),
        statuses=["ok" if s > 0.5 else "failed" for s in col["plan_ok"]],
        wbc_fallbacks=int(np.nanmax(fallbacks)) if fallbacks.size else 0)


def run_process_set(cfg: Config, options, task: str, duration_s: float, say) -> tuple[dict, LoopResult]:
    """Run the door's node set in options.mode; (summary fields, LoopResult)."""
    return _run_load_style(cfg, options, task, duration_s, say, launch_path=LAUNCH_PATH,
                           to_result=result_from_recording, plant_gets_overrides=True)
