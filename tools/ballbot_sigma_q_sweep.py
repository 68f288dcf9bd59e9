"""Choose the Kalman sigma_q of each learned ballbot controller on TRAINING trajectories.

For each trajectory: one ground-truth run, then every (model, sigma_q) pair; each run's
joint-position RMSE against the ground-truth run (lockstep, noisy sensors, one seed).
The test trajectory is not meant to be used here (it is refused).

    /work/venv/bin/python tools/ballbot_sigma_q_sweep.py --trajectories move_y arm_fold \\
        --models offset singletask multitask --sigma-q 1e-6 1e-5 1e-4
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot_stack.scenarios import RunOptions, scenario_module  # noqa: E402
from robot_stack.scenarios.ballbot.scenario import run_key, scenario_config  # noqa: E402
from robot_stack.scenarios.ballbot.trajectories import trajectory_names  # noqa: E402


def _joint_q(key: str, controller: str) -> np.ndarray:
    with np.load(Path("out") / "runs" / "ballbot" / f"{key}_{controller}.npz") as f:
        return f["q"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectories", nargs="+", default=["move_y", "arm_fold"])
    ap.add_argument("--models", nargs="+", default=["offset", "singletask", "multitask"])
    ap.add_argument("--sigma-q", nargs="+", type=float, default=[1e-6, 1e-5, 1e-4])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cfg = scenario_config()
    training, test = trajectory_names(cfg)
    bad = [t for t in args.trajectories if t not in training]
    if bad:
        raise SystemExit(f"not training trajectories: {bad} (training: {training}; {test!r} is the test)")
    mod = scenario_module("ballbot")
    task = cfg.string("default_task")
    duration = cfg.table("closed_loop").positive("duration_s")
    print(f"{'trajectory':<12} {'model':<11} {'sigma_q':>8} {'joint RMSE':>11} {'final EE [m]':>13}")
    for traj in args.trajectories:
        base = ["closed_loop.state_source=sensors", f"closed_loop.trajectory={traj}"]
        mod.run(RunOptions(controller="ground_truth", seed=args.seed, overrides=base, quiet=True))
        q_gt = _joint_q(run_key(task, traj, args.seed, duration, base), "ground_truth")
        for model in args.models:
            for sq in args.sigma_q:
                sets = base + [f"learning.sigma_q_per_model.{model}={sq:g}"]
                s = mod.run(RunOptions(controller=model, seed=args.seed, overrides=sets, quiet=True))
                q = _joint_q(run_key(task, traj, args.seed, duration, sets), model)
                n = min(len(q), len(q_gt))
                rmse = float(np.sqrt(np.mean((q[:n] - q_gt[:n]) ** 2)))
                print(f"{traj:<12} {model:<11} {sq:>8.0e} {rmse:>11.4f} {s['final_ee_error']:>13.4f}"
                      f"{'  FELL' if s['fell'] else ''}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
