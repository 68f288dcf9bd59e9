"""Typed settings of the tables both B1 + Z1 scenarios (load and door) have (see scenario_file.py);
each object's own tables are in its package (load_settings.py, door_settings.py)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from robot_stack.config import Config, setting
from robot_stack.scenarios.scenario_file import (OcpSettings, ScenarioFile, check_box, check_solver_table,
                                                 multitask_option_names, wbc_override_problem)


@dataclass(frozen=True, kw_only=True)
class ModelSettings:
    """[model] of the door: the MPC's gravity."""

    gravity_m_s2: float = setting(positive=True)


@dataclass(frozen=True, kw_only=True)
class B1Z1CostSettings:
    """[cost], the robot's part (l_r) and the gripper force's weight."""

    q_base_pos: tuple[float, ...] = setting(length=3)     # per m^2, base position
    q_base_rot: tuple[float, ...] = setting(length=3)     # per rad^2, base rotation vector
    q_base_vel: tuple[float, ...] = setting(length=3)     # per (m/s)^2
    q_base_omega: tuple[float, ...] = setting(length=3)   # per (rad/s)^2
    r_foot_force: float = setting(positive=True)          # per N^2 on (f_i - f_static)
    r_ee: tuple[float, ...] = setting(length=3)           # per N^2 on f_ee
    terminal_scale: float = setting(positive=True)        # Q_N = terminal_scale * Q


@dataclass(frozen=True, kw_only=True)
class B1Z1BoundsSettings:
    """[bounds] both objects have: friction, force floors and box, the arm's reach box."""

    mu: float = setting(positive=True)                    # friction pyramid (soft)
    fz_min_n: float = setting(positive=True)              # N, minimum normal force per foot
    ee_force_max_n: float = setting(positive=True)        # N, hard box on f_ee
    reach_min_m: tuple[float, ...] = setting(length=3)    # m, object - base origin (world), soft box
    reach_max_m: tuple[float, ...] = setting(length=3)    # m
    soft_l1: float = setting(min=0.0)                     # l1 price of a soft row's slack

    def __post_init__(self) -> None:
        check_box(self.reach_min_m, self.reach_max_m, "bounds.reach_min_m", "bounds.reach_max_m")


@dataclass(frozen=True, kw_only=True)
class B1Z1ClosedLoopSettings:
    """[closed_loop] both objects have (the lockstep loop and the nodes read it)."""

    mpc_rate_hz: float = setting(positive=True)           # Hz, RTI steps
    wbc_rate_hz: float = setting(positive=True)           # Hz, whole-body QP ticks
    state_source: str = setting(choices=("ground_truth", "estimator"))   # the robot state the controllers see
    fall_height_tolerance_m: float = setting(positive=True)  # m, |base z - initial| above this is a fall
    settle_s: float = setting(min=0.0)                    # s, no error samples before


@dataclass(frozen=True, kw_only=True)
class WbcSettings:
    """[wbc]: overrides of configs/wbc/b1_z1.toml (`WholeBodyController.from_config_file`)."""

    overrides: tuple[str, ...] = setting(check=wbc_override_problem)   # "a.b=VALUE" each, keys of that file


@dataclass(frozen=True, kw_only=True)
class CollectSettings:
    """[collect]: training data under the nominal MPC."""

    duration_s: float = setting(positive=True)            # s per task


@dataclass(frozen=True, kw_only=True)
class AdaptationSettings:
    """[adaptation]: the KalmanAdapter of the learned controllers."""

    sigma_q: float = setting(positive=True)               # random-walk variance of K per MPC tick
    # measurement variance of y (object's acceleration unit^2): "true_variance" = the variance of
    # measured minus true error on the training data (the simulator knows the true error),
    # "estimated" = KalmanAdapter's marginal likelihood on the first sigma_r_batch samples of a
    # run, "fixed" = sigma_r
    sigma_r_mode: str = setting("true_variance", choices=("true_variance", "estimated", "fixed"))
    sigma_r: float = setting(1.0, positive=True)          # the "fixed" variance
    sigma_r_batch: int = setting(50, min=2)               # samples of the "estimated" one
    innovation_gate_std: float = setting(0.0, min=0.0)    # predicted std of y beyond which K is kept; 0: off
    inflation_level: float = setting(0.0, min=0.0, max=0.999999)  # KalmanAdapter's adaptive process noise
                                                          # (chi-square level in (0, 1)); 0: off


@dataclass(frozen=True, kw_only=True)
class TrainingSettings:
    """[training]: the learned error models (controllers.trained_model)."""

    n_frequencies: int = setting(min=1)                   # multi-task / single-task trig features
    singletask_task: str                                  # the single-task model's task (one of training_tasks)
    nn_features: int = setting(min=1)                     # the neural network's linear features
    nn_iter: int = setting(min=1)                         # its training iterations
    multitask: dict[str, Any] = setting(default_factory=dict, keys=multitask_option_names)  # fit_multitask options
    seed: int = setting(0, min=0)                         # the training seed (a run's --seed is its noise seed)


def _velocity_command_problem(value: tuple[float, ...]) -> str | None:
    return None if all(math.isfinite(v) for v in value) else "must be finite"


@dataclass(frozen=True, kw_only=True)
class WalkingSettings:
    """[walking]: the gait the robot manipulates on (none in the scenario files: the defaults
    stand, as the paper's load experiment; select with --gait / --set walking.gait=trot).
    The gait's own keys are in configs/gaits/<gait>.toml (robot_stack.locomotion)."""

    gait: str = "stand"                                   # configs/gaits/<gait>.toml, or a path to a gait file
    gait_overrides: tuple[str, ...] = ()                  # "gait.KEY=VALUE" overrides of that file
    base_velocity: tuple[float, ...] = setting((0.0, 0.0, 0.0), length=3, check=_velocity_command_problem)
                                                          # (vx m/s, vy m/s, wz rad/s), heading frame, while walking
    start_s: float = setting(0.5, min=0.0)                # s, the start command (first lift-off: + the gait's transition_s)
    stop_s: float = setting(math.inf, min=0.0)            # s, the stop command (inf: walk to the end)

    def __post_init__(self) -> None:
        if not self.stop_s > self.start_s:
            raise ValueError(f"walking.stop_s {self.stop_s} must be after walking.start_s {self.start_s}")


@dataclass(frozen=True, kw_only=True)
class B1Z1ScenarioSettings(ScenarioFile):
    """The top-level keys and the tables both B1 + Z1 scenarios have."""

    default_task: str                                     # the plant task of `run` without --task
    training_tasks: tuple[str, ...] = setting(min_length=1)  # the tasks the learned models are trained on
    duration_s: float = setting(positive=True)            # s, default run length
    models_dir: str                                       # trained models (relative to the working directory)
    tasks_dir: str                                        # collected task data
    plots_dir: str                                        # run plots
    ocp: OcpSettings
    wbc: WbcSettings
    adaptation: AdaptationSettings
    training: TrainingSettings
    solver: Config = setting(check=check_solver_table)    # SolverOptions.from_config reads it
    model: ModelSettings                                  # an object adds its own keys in a subclass
    closed_loop: B1Z1ClosedLoopSettings
    collect: CollectSettings
    walking: WalkingSettings = setting(default_factory=WalkingSettings)

    def __post_init__(self) -> None:
        if self.training.singletask_task not in self.training_tasks:
            raise ValueError(f"training.singletask_task {self.training.singletask_task!r} is not one of "
                             f"training_tasks {list(self.training_tasks)}")
