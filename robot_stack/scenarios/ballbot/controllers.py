"""The ballbot's controllers: nominal (the config's model), ground_truth (the plant task's
perturbation applied to the controller's model), offset / singletask / multitask (the nominal
model plus a learned error model, adapted online by a KalmanAdapter every MPC tick; trained on
demand from the collected task data and cached under out/models/, its predictions bounded to
the training range by prediction_guard.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.models.robots import robot
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings, GuardSettings
from robot_stack.scenarios.ballbot.closed_loop import build_controller, sampler_noise_var
from robot_stack.scenarios.ballbot.collection import collect_trajectories
from robot_stack.scenarios.ballbot.training import trained_model

CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask")
LEARNED = ("offset", "singletask", "multitask")


def learned_model(settings: BallbotScenarioSettings, name: str, out_dir: Path, progress=None):
    """The learned error model `name` (trained on first use with the training seed; its training
    data collected under the nominal MPC on the settings' default task, noise seed = the training seed)."""
    def collect(names: list[str], folder: Path) -> None:
        collect_trajectories(settings, names, settings.default_task, folder, settings.learning.seed, progress)

    return trained_model(settings, name, out_dir, collect, progress=progress)


def make_controller(settings: BallbotScenarioSettings, name: str, task_name: str, out_dir: Path,
                    progress=None, measurement_var: np.ndarray | None = None):
    """(the controller `name` for a run on plant task `task_name`, the nominal Pinocchio model).

    `measurement_var` (8,): the error samples' noise variance for the Kalman filter; default
    that of the lockstep `ErrorSampler` on this task with the settings' state source.
    """
    from sim_bridge.tasks import load_task

    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r} for scenario 'ballbot'; expected one of {list(CONTROLLERS)}")
    radius = BallbotParameters.from_config().ball_radius
    nominal = robot("ballbot")
    if name == "nominal":
        return build_controller(settings, name, nominal, radius), nominal
    if name == "ground_truth":
        perturbation = load_task(task_name).robot_perturbation()
        truth = robot("ballbot", perturbation=perturbation)
        suffix = "_gt" if perturbation is not None else ""
        return build_controller(settings, name, truth, radius, name_suffix=suffix), nominal
    model = guarded(settings.learning.guard, learned_model(settings, name, out_dir, progress=progress), out_dir)
    if measurement_var is None:
        measurement_var = sampler_noise_var(settings, task_name)
    return build_controller(settings, name, nominal, radius, error_model=model, name_suffix=f"_{name}",
                            measurement_var=measurement_var), nominal


def guarded(guard: GuardSettings, model, out_dir: Path):
    """`model` with its predictions bounded to its training errors' range ([learning.guard], prediction_guard.py)."""
    from robot_stack.scenarios.ballbot.prediction_guard import BoundedErrorModel, prediction_bounds
    from robot_stack.scenarios.ballbot.training import data_range

    if not guard.enabled:
        return model
    low, high = prediction_bounds(*data_range(model, out_dir, "y"), guard.margin, guard.min_width)
    z_low = z_high = None
    if guard.domain:
        z_low, z_high = prediction_bounds(*data_range(model, out_dir, "z"), guard.domain_margin,
                                          guard.domain_min_width)
    return BoundedErrorModel(model, low, high, guard.smoothness, z_low, z_high, guard.domain_softness)
