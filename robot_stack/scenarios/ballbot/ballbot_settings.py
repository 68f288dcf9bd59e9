"""Typed settings of configs/scenarios/ballbot.toml (see robot_stack/scenarios/scenario_file.py)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from robot_stack.config import Config, setting
from robot_stack.scenarios.scenario_file import OcpSettings, ScenarioFile, check_solver_table, multitask_option_names


BALLBOT_LEARNED = ("offset", "singletask", "multitask")                     # ballbot's learned controllers


def below_half(value: float) -> str | None:
    return None if value < 0.5 else f"must be < 0.5 (a fraction of the range), got {value}"


@dataclass(frozen=True, kw_only=True)
class BallbotOcpSettings(OcpSettings):
    """[ocp] of the ballbot (with its default name and `expand`)."""

    name: str = "ballbot"
    expand: bool = True                                   # scalar (true) or matrix-valued stage functions


@dataclass(frozen=True, kw_only=True)
class BallbotCostSettings:
    """[cost] of the ballbot: stage residual weights (0.5 w r^2), all >= 0."""

    ee_position: tuple[float, ...] = setting(length=3, min=0.0)  # per m^2, end-effector position
    tilt: tuple[float, ...] = setting(length=2, min=0.0)         # per rad^2, base pitch, roll
    tilt_rate: tuple[float, ...] = setting(length=2, min=0.0)    # per (rad/s)^2
    yaw: float = setting(min=0.0)                                # per rad^2, base yaw to yaw_reference
    velocity: tuple[float, ...] = setting(length=8, min=0.0)     # joint-rate damping
    arm_posture: tuple[float, ...] = setting(length=3, min=0.0)  # per rad^2, arm joints to arm_home
    effort: tuple[float, ...] = setting(length=6)                # per (N m)^2, inputs
    terminal_scale: float = setting(positive=True)               # terminal weights = stage weights * this
    yaw_reference: float                                         # rad
    arm_home: tuple[float, ...] = setting(length=3)              # rad, arm joints


@dataclass(frozen=True, kw_only=True)
class BallbotLimitsSettings:
    """[limits]: soft bounds on the arm joints and the torques."""

    soft_l1: float = setting(min=0.0)
    soft_l2: float = setting(min=0.0)
    joint_margin: float = setting(min=0.0)                # rad inside each arm joint's range
    torque_scale: float = setting(positive=True)          # soft torque bound = model limit * this


@dataclass(frozen=True, kw_only=True)
class BallbotClosedLoopSettings:
    """[closed_loop] of the ballbot (lockstep loop and the real-time node set)."""

    plant_rate_hz: float = setting(positive=True)         # Hz
    mpc_rate_hz: float = setting(positive=True)           # Hz
    controller_rate_hz: float = setting(positive=True)    # Hz, the feedback node
    trajectory: str | None = None                         # the target trajectory of `run`; None: trajectories.test
    duration_s: float = setting(positive=True)            # s, default run length
    fall_tilt_deg: float = setting(positive=True)         # deg, a tilt above this is a fall
    state_source: str = setting("ground_truth", choices=("ground_truth", "sensors"))
    q0: tuple[float, ...] = setting(length=8)             # initial Pinocchio q: ball x, y m, yaw, pitch, roll, arm rad


@dataclass(frozen=True, kw_only=True)
class FeedbackSettings:
    """[feedback]: the 400 Hz node's LQR about the upright home posture."""

    lqr_q: tuple[float, ...] = setting(length=16)         # state weights (q, v)
    lqr_r: tuple[float, ...] = setting(length=6)          # input weights
    gain_scale: float = setting(positive=True)            # K_lqr multiplier


@dataclass(frozen=True, kw_only=True)
class TrajectorySettings:
    """[trajectories.<name>]: piecewise-constant end-effector targets."""

    # [start time s, x m, y m, z m] rows, world frame; times strictly increasing
    targets: tuple[tuple[float, float, float, float], ...] = setting(min_length=1, increasing=True)


@dataclass(frozen=True, kw_only=True)
class TrajectoriesSettings:
    """[trajectories]: the training and test trajectories and each one's targets."""

    training: tuple[str, ...] = setting(min_length=1)     # trajectory names
    test: str                                             # the unseen trajectory
    duration_s: float = setting(positive=True)            # s, collection run length
    named: dict[str, TrajectorySettings] = setting(default_factory=dict, rest=True)  # every other sub-table

    def __post_init__(self) -> None:
        missing = [n for n in (*self.training, self.test) if n not in self.named]
        if missing:
            raise ValueError(f"trajectories {missing} are named in training / test but have no "
                             f"[trajectories.<name>] table; known: {sorted(self.named)}")


@dataclass(frozen=True, kw_only=True)
class GuardSettings:
    """[learning.guard]: bounds on every learned model's prediction (prediction_guard.py)."""

    enabled: bool = True
    margin: float = setting(min=0.0)                      # training range of y widened by margin * width each side
    min_width: float = setting(positive=True)             # m/s^2, rad/s^2: the narrowest range of one component
    smoothness: float = setting(positive=True, check=below_half)  # soft clip's knee, fraction of the range
    domain: bool = True                                   # fade outside the training inputs' box
    domain_margin: float = setting(min=0.0)
    domain_min_width: float = setting(positive=True)      # rad, rad/s, m/s: the narrowest box side
    domain_softness: float = setting(positive=True, check=below_half)  # fade width, fraction of the box side


@dataclass(frozen=True, kw_only=True)
class LearningSettings:
    """[learning] of the ballbot: training and the Kalman adaptation."""

    n_frequencies: int = setting(min=1)
    sigma_q: float = setting(min=0.0)                     # Kalman random-walk variance per MPC tick
    sigma_q_per_model: dict[str, float] = setting(default_factory=dict, keys=BALLBOT_LEARNED, min=0.0)
    sigma_r_mode: str = setting("true_variance", choices=("true_variance", "noise_plus_residual", "fixed"))
    sigma_r: float = setting(positive=True)               # (m/s^2)^2, the "fixed" measurement variance
    sigma_r_min: float = setting(positive=True)           # (m/s^2)^2, floor of the other two
    estimate_sigma_r: bool = False                        # sigma_r from the first sigma_r_batch samples
    sigma_r_batch: int = setting(50, min=2)
    train_stride: int = setting(1, min=1)                 # train on every n-th collected sample
    accel_window: int = setting(min=2)                    # plant steps per error sample
    guard: GuardSettings
    multitask: dict[str, Any] = setting(default_factory=dict, keys=multitask_option_names)  # fit_multitask options
    seed: int = setting(0, min=0)                         # the training seed (a run's --seed is its noise seed)


@dataclass(frozen=True, kw_only=True)
class BallbotScenarioSettings(ScenarioFile):
    """configs/scenarios/ballbot.toml."""

    SCENARIO = "ballbot"

    default_task: str                                     # the plant task of `run` without --task
    ocp: BallbotOcpSettings
    cost: BallbotCostSettings
    limits: BallbotLimitsSettings
    solver: Config = setting(check=check_solver_table)    # SolverOptions.from_config reads it
    closed_loop: BallbotClosedLoopSettings
    feedback: FeedbackSettings
    trajectories: TrajectoriesSettings
    learning: LearningSettings

    def __post_init__(self) -> None:
        name = self.closed_loop.trajectory
        if name is not None and name not in self.trajectories.named:
            raise ValueError(f"closed_loop.trajectory {name!r} is not a [trajectories.<name>] table; "
                             f"known: {sorted(self.trajectories.named)}")

    @property
    def run_trajectory(self) -> str:
        """The trajectory of `run`: closed_loop.trajectory, else trajectories.test."""
        return self.closed_loop.trajectory or self.trajectories.test
