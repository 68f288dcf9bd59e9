"""The ground-truth run a ballbot experiment measures the joint-position RMSE against.

The ballbot's figure of merit (paper Fig. 4) is the RMSE of all eight joint positions along the
closed loop against the ground-truth MPC's run with the same trajectory, seed, duration and
config. Each experiment keeps the ground-truth joint trajectory of a (trajectory, seed) in its
results folder, <out>/ground_truth/<trajectory>__seed<k>.npz (t [s], q), written by the
ground-truth run; a run that finds it missing (a resumed sweep in a new folder, another executor)
makes it itself, so every run stands on its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

SCENARIO = "ballbot"


def trajectory_of(settings) -> str:
    """The end-effector trajectory a run with these ballbot settings follows ([closed_loop] trajectory,
    else the test one)."""
    return settings.run_trajectory


def run_duration_s(cfg, duration_s: float | None) -> float:
    """The run length [s]: duration_s, else the config's [closed_loop] duration_s."""
    return duration_s or cfg.table("closed_loop").positive("duration_s")


def reference_path(out: Path, trajectory: str, seed: int) -> Path:
    return Path(out) / "ground_truth" / f"{trajectory}__seed{seed}.npz"


def joint_positions(log: Any) -> np.ndarray:
    """(n, 8) true joint positions at the plant rate from a ballbot run's log."""
    return np.asarray(log["q_plant"], float)


def save_reference(out: Path, trajectory: str, seed: int, log: Any) -> Path:
    """Keep a ground-truth run's joint trajectory for the other runs of (trajectory, seed)."""
    path = reference_path(out, trajectory, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, t=np.asarray(log["t_plant"], float), q=joint_positions(log))
    return path


def reference_q(out: Path, trajectory: str, seed: int, duration_s: float | None, overrides: list[str]) -> np.ndarray:
    """The ground-truth joint trajectory of (trajectory, seed): the kept one, else a ground-truth run
    (lockstep, `overrides`) made and kept now."""
    from robot_stack.scenarios import RunOptions, scenario

    path = reference_path(out, trajectory, seed)
    if not path.is_file():
        log = scenario(SCENARIO).run(RunOptions(controller="ground_truth", seed=seed, duration_s=duration_s,
                                                overrides=overrides, quiet=True, save_plots=False)).log
        save_reference(out, trajectory, seed, log)
    with np.load(path) as f:
        return f["q"]


def joint_rmse(q: np.ndarray, q_ref: np.ndarray) -> float:
    """RMSE of all joint positions (rad and m mixed) over the common time span of two runs."""
    n = min(len(q), len(q_ref))
    return float(np.sqrt(np.mean((np.asarray(q)[:n] - np.asarray(q_ref)[:n]) ** 2)))
