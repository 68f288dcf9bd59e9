"""The ballbot's training data: the nominal MPC along each training trajectory, one TaskData each."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from robot_stack.learning.task_data import TaskData
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.models.robots import robot
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings
from robot_stack.scenarios.ballbot.closed_loop import build_controller, run_lockstep
from robot_stack.scenarios.ballbot.ocp import EE_FRAME, ERROR_INPUTS, ERROR_OUTPUTS
from robot_stack.scenarios.ballbot.trajectories import load_trajectory


def ee_function(model: pin.Model):
    """q -> the end effector's world position (3,) m."""
    data, fid = model.createData(), model.getFrameId(EE_FRAME)

    def ee(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].translation.copy()
    return ee


def collect_task(settings: BallbotScenarioSettings, trajectory_name: str, task_name: str, seed: int = 0,
                 progress=None) -> TaskData:
    """Run the nominal MPC on `task_name` along one trajectory; the acceleration errors as TaskData."""
    from sim_bridge.plant import Plant

    nominal = robot("ballbot")
    radius = BallbotParameters.from_config().ball_radius
    controller = build_controller(settings, "nominal", nominal, radius)
    duration = settings.trajectories.duration_s
    plant = Plant(task_name, seed=seed)
    logs = run_lockstep(settings, controller, plant, load_trajectory(settings.trajectories, trajectory_name),
                        duration, nominal, radius, ee_function(nominal), progress)
    if logs["fell"]:
        raise RuntimeError(f"the nominal MPC fell on trajectory {trajectory_name!r}: no data collected")
    n = len(logs["z"])
    return TaskData(z=logs["z"], y=logs["y"], name=trajectory_name, t=logs["t"][len(logs["t"]) - n:],
                    input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS,
                    meta={"task": task_name, "seed": seed})


def collect_trajectories(settings: BallbotScenarioSettings, names: list[str], task_name: str, folder: Path,
                         seed: int = 0, progress=None) -> list[str]:
    """collect_task for each trajectory name; the files <folder>/<name>.npz written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for name in names:
        data = collect_task(settings, name, task_name, seed, progress)
        path = folder / f"{name}.npz"
        data.save(path)
        files.append(str(path))
    return files
