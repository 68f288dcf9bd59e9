"""The ballbot scenario's run and collect (the scenario-module protocol's implementation).

Controllers: nominal (the config's model), ground_truth (the plant task's perturbation
applied to the controller's model), offset / singletask / multitask (nominal model plus
a learned error model, adapted online by a KalmanAdapter every MPC tick; trained on
demand from the collected task data and cached under out/models/).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pinocchio as pin

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.learning.task_data import TaskData
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.models.robots import robot
from robot_stack.scenarios.ballbot.closed_loop import (build_controller, run_lockstep, sampler_noise_var,
                                                      summarize)
from robot_stack.scenarios.ballbot.ocp import EE_FRAME, ERROR_INPUTS, ERROR_OUTPUTS
from robot_stack.scenarios.ballbot.trajectories import load_trajectory, trajectory_names

CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask")
LEARNED = ("offset", "singletask", "multitask")
CONFIG_PATH = repo_configs_dir() / "scenarios" / "ballbot.toml"


def scenario_config(overrides: list[str] | None = None) -> Config:
    """configs/scenarios/ballbot.toml with `--set KEY=VALUE` overrides."""
    cfg = Config.load(CONFIG_PATH)
    return cfg.with_overrides(list(overrides)) if overrides else cfg


def default_task(cfg: Config | None = None) -> str:
    return (cfg or scenario_config()).string("default_task")


def _ee_function(model: pin.Model):
    data, fid = model.createData(), model.getFrameId(EE_FRAME)

    def ee(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].translation.copy()
    return ee


def make_controller(cfg: Config, name: str, task_name: str, out_dir: Path, seed: int = 0, progress=None,
                    measurement_var: np.ndarray | None = None):
    """The controller `name` for a run on plant task `task_name` (training a model if needed).

    `measurement_var` (8,): the error samples' noise variance for the Kalman filter; default
    that of the lockstep `ErrorSampler` on this task with the config's state source.
    """
    from sim_bridge.tasks import load_task

    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r} for scenario 'ballbot'; expected one of {list(CONTROLLERS)}")
    radius = BallbotParameters.from_config().ball_radius
    nominal = robot("ballbot")
    if name == "nominal":
        return build_controller(cfg, name, nominal, radius), nominal
    if name == "ground_truth":
        perturbation = load_task(task_name).robot_perturbation()
        truth = robot("ballbot", perturbation=perturbation)
        suffix = "_gt" if perturbation is not None else ""
        return build_controller(cfg, name, truth, radius, name_suffix=suffix), nominal
    from robot_stack.scenarios.ballbot.training import trained_model

    model = guarded(cfg, trained_model(cfg, name, out_dir, seed=seed, progress=progress), out_dir)
    if measurement_var is None:
        measurement_var = sampler_noise_var(cfg, task_name)
    return build_controller(cfg, name, nominal, radius, error_model=model, name_suffix=f"_{name}",
                            measurement_var=measurement_var), nominal


def guarded(cfg: Config, model, out_dir: Path):
    """`model` with its predictions bounded to its training errors' range ([learning.guard], prediction_guard.py)."""
    from robot_stack.scenarios.ballbot.prediction_guard import BoundedErrorModel, prediction_bounds
    from robot_stack.scenarios.ballbot.training import data_range

    g = cfg.table("learning").table("guard")
    if not g.get("enabled", True, type=bool):
        return model
    low, high = prediction_bounds(*data_range(model, out_dir, "y"), g.number("margin", min=0.0),
                                  g.positive("min_width"))
    z_low = z_high = None
    if g.get("domain", True, type=bool):
        z_low, z_high = prediction_bounds(*data_range(model, out_dir, "z"), g.number("domain_margin", min=0.0),
                                          g.positive("domain_min_width"))
    return BoundedErrorModel(model, low, high, g.positive("smoothness"), z_low, z_high,
                             g.positive("domain_softness"))


def run(options) -> dict:
    """One closed-loop run (lockstep) on the test trajectory; returns the JSON summary."""
    from sim_bridge.plant import Plant

    if options.mode not in ("lockstep", "realtime"):
        raise ValueError(f"mode {options.mode!r} is not available for 'ballbot'; use 'lockstep' or 'realtime'")
    cfg = scenario_config(options.overrides)
    if options.controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {options.controller!r} for scenario 'ballbot'; "
                         f"expected one of {list(CONTROLLERS)}")
    if options.mode == "realtime":
        return run_realtime(cfg, options)
    task_name = options.task or default_task(cfg)
    say = None if options.quiet else print
    controller, nominal = make_controller(cfg, options.controller, task_name, Path("out"), options.seed, say)
    traj_name = cfg.table("closed_loop").string("trajectory", trajectory_names(cfg)[1])
    trajectory = load_trajectory(cfg, traj_name)
    duration = options.duration_s or cfg.table("closed_loop").positive("duration_s")
    plant = Plant(task_name, seed=options.seed)
    radius = BallbotParameters.from_config().ball_radius
    logs = run_lockstep(cfg, controller, plant, trajectory, duration, nominal, radius, _ee_function(nominal), say)
    summary = {"scenario": "ballbot", "controller": options.controller, "task": task_name,
               "trajectory": traj_name, "seed": options.seed, **summarize(cfg, logs)}
    key = run_key(task_name, traj_name, options.seed, duration, options.overrides)
    save_joint_trajectory(Path("out"), key, options.controller, logs)
    summary["joint_rmse_vs_ground_truth"] = joint_rmse_vs_ground_truth(Path("out"), key, logs)
    if options.plots:
        from robot_stack.scenarios.ballbot.plots import plot_run

        summary["plots"] = plot_run(logs, Path(options.plots), f"ballbot_{options.controller}")
    return summary


LAUNCH_PATH = repo_configs_dir() / "launch" / "ballbot.toml"


def run_realtime(cfg: Config, options) -> dict:
    """The same run as processes on the wall clock (configs/launch/ballbot.toml), judged from
    its recording: balance and end-effector error from the plant's scalars, rates and RTI
    timing from the runtime's telemetry. Scenario `--set` overrides apply to the MPC and
    feedback nodes; the learned models must be trained (a lockstep run trains them)."""
    import tempfile

    from robot_stack.runtime.inspect_recording import inspect_recording, read_recording
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.launcher import launch

    task_name = options.task or default_task(cfg)
    traj_name = cfg.table("closed_loop").string("trajectory", trajectory_names(cfg)[1])
    if options.controller in LEARNED:  # train before the processes start (startup timeout)
        from robot_stack.scenarios.ballbot.training import trained_model

        trained_model(cfg, options.controller, Path("out"), seed=options.seed)
    duration = options.duration_s or cfg.table("closed_loop").positive("duration_s")
    source = cfg.table("closed_loop").string("state_source", "ground_truth")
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
    err = np.linalg.norm(ee - load_trajectory(cfg, traj_name).at(t), axis=1)
    nodes = {nd["name"]: nd for nd in report["nodes"]}
    fall = cfg.table("closed_loop").positive("fall_tilt_deg")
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


def collect_task(cfg: Config, trajectory_name: str, task_name: str, seed: int = 0, progress=None) -> TaskData:
    """Run the nominal MPC on `task_name` along one trajectory; the acceleration errors as TaskData."""
    from sim_bridge.plant import Plant

    controller, nominal = make_controller(cfg, "nominal", task_name, Path("out"))
    radius = BallbotParameters.from_config().ball_radius
    duration = cfg.table("trajectories").positive("duration_s")
    plant = Plant(task_name, seed=seed)
    logs = run_lockstep(cfg, controller, plant, load_trajectory(cfg, trajectory_name), duration, nominal, radius,
                        _ee_function(nominal), progress)
    if logs["fell"]:
        raise RuntimeError(f"the nominal MPC fell on trajectory {trajectory_name!r}: no data collected")
    n = len(logs["z"])
    return TaskData(z=logs["z"], y=logs["y"], name=trajectory_name, t=logs["t"][len(logs["t"]) - n:],
                    input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS,
                    meta={"task": task_name, "seed": seed})


def collect(options) -> list[str]:
    """Write one TaskData file per training trajectory (default out/tasks/ballbot/<name>.npz)."""
    cfg = scenario_config(options.overrides)
    training, test = trajectory_names(cfg)
    names = options.tasks or training
    unknown = [n for n in names if n not in training + [test]]
    if unknown:
        raise ValueError(f"unknown ballbot trajectories {unknown}; known: {training + [test]}")
    out = Path(options.out_dir or Path("out") / "tasks" / "ballbot")
    out.mkdir(parents=True, exist_ok=True)
    task_name = default_task(cfg)
    files = []
    for name in names:
        data = collect_task(cfg, name, task_name, options.seed, None if options.quiet else print)
        path = out / f"{name}.npz"
        data.save(path)
        files.append(str(path))
    return files
