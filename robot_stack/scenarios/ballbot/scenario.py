"""The ballbot scenario (paper Sec. III-1, IV-B): the scenario protocol's implementation.

`SCENARIO` (a `BallbotScenario`) runs the 8-DoF ballbot with a 3-DoF arm under a full-dynamics
adaptive MPC in lockstep (closed_loop.py) or as processes in real time
(configs/launch/ballbot.toml), collects the training trajectories under the nominal MPC
(collection.py) and builds the controllers (controllers.py). Numbers: configs/scenarios/ballbot.toml,
read once per run into its typed settings (ballbot_settings.py) that every part is given.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings
from robot_stack.scenarios.ballbot.closed_loop import run_lockstep, summarise
from robot_stack.scenarios.ballbot.collection import collect_trajectories, ee_function
from robot_stack.scenarios.ballbot.controllers import CONTROLLERS, LEARNED, learned_model, make_controller
from robot_stack.scenarios.ballbot.trajectories import load_trajectory, trajectory_names
from robot_stack.scenarios.protocol import CollectOptions, RunOptions, RunResult, check_run_options

CONFIG_PATH = repo_configs_dir() / "scenarios" / "ballbot.toml"
LAUNCH_PATH = repo_configs_dir() / "launch" / "ballbot.toml"
OUT_DIR = Path("out")   # task data, models and runs, relative to the working directory


class BallbotScenario:
    """The ballbot's scenario protocol (see the module docstring)."""

    name = "ballbot"
    controllers = CONTROLLERS
    modes = ("lockstep", "realtime")

    def settings(self, overrides: list[str] | tuple[str, ...] = ()) -> BallbotScenarioSettings:
        """configs/scenarios/ballbot.toml with `--set KEY=VALUE` overrides as its typed settings
        (ballbot_settings.py): an unknown key, in the file or an override, is a ConfigError (with
        the keys it could have meant), so is a missing or ill-typed value."""
        return BallbotScenarioSettings.load(list(overrides), CONFIG_PATH)[0]

    def config(self, overrides: list[str] | tuple[str, ...] = ()) -> Config:
        """The same file with the overrides as a raw Config (checked as `settings` checks it)."""
        return BallbotScenarioSettings.load(list(overrides), CONFIG_PATH)[1]

    def default_task(self, cfg: Config) -> str:
        """The plant task a run uses unless told otherwise (the config's default_task)."""
        return cfg.string("default_task")

    def run(self, options: RunOptions) -> RunResult:
        """One closed-loop run on the test trajectory (lockstep, or real time: run_realtime)."""
        from sim_bridge.plant import Plant

        check_run_options(self, options)
        settings = self.settings(options.overrides)
        if options.mode == "realtime":
            return RunResult(run_realtime(settings, options), None)
        task_name = options.task or settings.default_task
        say = None if options.quiet else print
        controller, nominal = make_controller(settings, options.controller, task_name, OUT_DIR, say)
        traj_name = settings.run_trajectory
        trajectory = load_trajectory(settings.trajectories, traj_name)
        duration = options.duration_s or settings.closed_loop.duration_s
        plant = Plant(task_name, seed=options.seed)
        radius = BallbotParameters.from_config().ball_radius
        logs = run_lockstep(settings, controller, plant, trajectory, duration, nominal, radius, ee_function(nominal),
                            say)
        summary = {"scenario": "ballbot", "controller": options.controller, "task": task_name,
                   "trajectory": traj_name, "seed": options.seed, "mode": options.mode, **summarise(settings, logs)}
        key = run_key(task_name, traj_name, options.seed, duration, options.overrides)
        save_joint_trajectory(OUT_DIR, key, options.controller, logs)
        summary["joint_rmse_vs_ground_truth"] = joint_rmse_vs_ground_truth(OUT_DIR, key, logs)
        if options.plots and options.save_plots:
            from robot_stack.scenarios.ballbot.plots import plot_run

            summary["plots"] = plot_run(logs, Path(options.plots), f"ballbot_{options.controller}")
        return RunResult(summary, logs)

    def collect(self, options: CollectOptions) -> list[str]:
        """One TaskData file per training trajectory (default out/tasks/ballbot/<name>.npz)."""
        settings = self.settings(options.overrides)
        training, test = trajectory_names(settings.trajectories)
        names = options.tasks or training
        unknown = [n for n in names if n not in training + [test]]
        if unknown:
            raise ValueError(f"unknown ballbot trajectories {unknown}; known: {training + [test]}")
        folder = Path(options.out_dir) if options.out_dir else OUT_DIR / "tasks" / "ballbot"
        return collect_trajectories(settings, names, settings.default_task, folder, options.seed,
                                    None if options.quiet else print)


def run_realtime(settings: BallbotScenarioSettings, options: RunOptions) -> dict:
    """The same run as processes on the wall clock (configs/launch/ballbot.toml), judged from
    its recording: balance and end-effector error from the plant's scalars, rates and RTI
    timing from the runtime's telemetry. Scenario `--set` overrides apply to the MPC and
    feedback nodes; the learned models must be trained (a lockstep run trains them)."""
    import tempfile

    from robot_stack.runtime.inspect_recording import inspect_recording, read_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.launcher import launch

    task_name = options.task or settings.default_task
    traj_name = settings.run_trajectory
    if options.controller in LEARNED:  # train before the processes start (startup timeout)
        learned_model(settings, options.controller, OUT_DIR)
    duration = options.duration_s or settings.closed_loop.duration_s
    source = settings.closed_loop.state_source
    sets = [f"nodes.mpc.params.controller={options.controller}", f"nodes.plant.params.task={task_name}",
            f"nodes.mpc.params.task={task_name}", f"nodes.mpc.params.trajectory={traj_name}",
            f"nodes.mpc.params.state_source={source}", f"nodes.controller.params.state_source={source}",
            f"launch.seed={options.seed}"]
    if options.overrides:
        listed = "[" + ", ".join(json.dumps(o) for o in options.overrides) + "]"
        sets += [f"nodes.mpc.params.overrides={listed}", f"nodes.controller.params.overrides={listed}"]
    spec = load_launch_config(LAUNCH_PATH, sets)
    record = options.record or str(Path(tempfile.mkdtemp(prefix="ballbot_rt_")) / "run.rrd")
    result = launch(spec, "realtime", duration, record, announce=(lambda s: None) if options.quiet else print)
    data = read_recording(record)
    report = inspect_recording(record)
    sc = {k.rsplit("/", 1)[1]: v["value"] for k, v in data.scalars.items() if k.startswith("/nodes/plant/scalars/")}
    tilt = np.degrees(np.arccos(np.clip(np.cos(sc["pitch"]) * np.cos(sc["roll"]), -1.0, 1.0)))
    n = min(len(sc["ee_x"]), len(sc["ee_y"]), len(sc["ee_z"]))
    ee = np.stack([sc["ee_x"][:n], sc["ee_y"][:n], sc["ee_z"][:n]], axis=1)
    t = np.arange(n) / spec.node("plant").rate_hz
    err = np.linalg.norm(ee - load_trajectory(settings.trajectories, traj_name).at(t), axis=1)
    nodes = {nd["name"]: nd for nd in report["nodes"]}
    fall = settings.closed_loop.fall_tilt_deg
    return {"scenario": "ballbot", "controller": options.controller, "task": task_name, "trajectory": traj_name,
            "seed": options.seed, "mode": "realtime", "tracking_rmse": float(np.sqrt(np.mean(err**2))),
            "final_error": float(err[-1]), "final_ee_error": float(err[-1]),
            "fell": bool(tilt.max() > fall), "max_tilt_deg": float(tilt.max()),
            "mpc_rate_hz": nodes["mpc"]["rate_hz"], "rti_ms_median": nodes["mpc"]["compute_ms"]["p50"],
            "rti_ms_p99": nodes["mpc"]["compute_ms"]["p99"], "controller_rate_hz": nodes["controller"]["rate_hz"],
            "deadline_miss_fraction": {k: v["deadline_miss_fraction"] for k, v in nodes.items()},
            "budgets_met": report["budgets_met"], "exit_code": result.exit_code, "recording": record}


def run_key(task: str, trajectory: str, seed: int, duration_s: float, overrides: list[str]) -> str:
    """Runs with the same key are comparable (same plant task, targets, noise seed, config)."""
    digest = hashlib.sha256("\n".join(sorted(overrides)).encode()).hexdigest()[:8]
    return f"{task}_{trajectory}_seed{seed}_{duration_s:g}s_{digest}"


def _run_file(out_dir: Path, key: str, controller: str) -> Path:
    return Path(out_dir) / "runs" / "ballbot" / f"{key}_{controller}.npz"


def save_joint_trajectory(out_dir: Path, key: str, controller: str, logs: dict) -> Path:
    """The plant-rate true joint trajectory of a run (for joint RMSE against ground truth)."""
    path = _run_file(out_dir, key, controller)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, t=logs["t_plant"], q=logs["q_plant"])
    return path


def joint_rmse_vs_ground_truth(out_dir: Path, key: str, logs: dict) -> float | None:
    """RMSE [rad, m mixed: all 8 joint positions] of this run's q vs the ground-truth run with
    the same key over their common time span; None if no such run is stored."""
    path = _run_file(out_dir, key, "ground_truth")
    if not path.is_file():
        return None
    with np.load(path) as f:
        q_gt = f["q"]
    n = min(len(q_gt), len(logs["q_plant"]))
    return float(np.sqrt(np.mean((logs["q_plant"][:n] - q_gt[:n]) ** 2)))


SCENARIO = BallbotScenario()
