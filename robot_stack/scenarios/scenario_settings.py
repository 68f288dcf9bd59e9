"""Typed settings of the scenario configs: configs/scenarios/{b1_z1_load,b1_z1_door,ballbot}.toml.

One frozen dataclass per table, its fields named as the table's keys (units in the key
names or in the comment beside each field), with the defaults and checks the scenario code
applies when it reads them. A scenario reads its file once, when it starts:

    settings, cfg = LoadScenarioSettings.load(options.overrides)

`settings` holds every value checked; `cfg` is the same file with the overrides as a raw
Config (for the library code that reads a table itself, e.g. `SolverOptions.from_config`).
A key that no dataclass names, in the file or in a `--set` override, is a ConfigError
naming the file and the key, with the keys it could have meant.

The load (b1_z1_load) and the door (b1_z1_door) share a table's dataclass where their keys
agree (`OcpSettings`, `WbcSettings`, `AdaptationSettings`, `TrainingSettings`, [solver]);
where they differ, a common base holds the shared keys and a Load... / Door... subclass the
object's own (model, cost, bounds, closed_loop, collect).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Any, Iterable, Self

from robot_stack.config import (Config, ConfigError, check_keys, close_matches, load_settings, repo_configs_dir,
                                setting)

#: (start time s, value) rows of a piecewise reference
Rows2 = tuple[tuple[float, float], ...]

ARM_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")   # the Z1 arm's joints
BALLBOT_LEARNED = ("offset", "singletask", "multitask")                     # ballbot's learned controllers


# -- checks against the libraries that read a table themselves -----------------------------------------------

def check_solver_table(solver: Config) -> None:
    """[solver] keys against `robot_stack.mpc.SolverOptions` (and [solver.codegen] against
    `CodegenOptions`); the values by building the options (the QP solvers' own option
    tables, [solver.hpipm] etc., pass through unchecked)."""
    from robot_stack.codegen import CodegenOptions
    from robot_stack.mpc import SolverOptions

    check_keys(solver, [f.name for f in dataclasses.fields(SolverOptions)])
    if "codegen" in solver:
        check_keys(solver.table("codegen"), [f.name for f in dataclasses.fields(CodegenOptions)])
    try:
        SolverOptions.from_config(solver)
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"{solver.source}: table '{solver.path}': {exc}") from exc


def multitask_option_names() -> tuple[str, ...]:
    """The keyword options `robot_stack.learning.fit_multitask` accepts (split and search)."""
    from robot_stack.learning.component_data import SPLIT_OPTIONS
    from robot_stack.learning.trig_fitting import TrigSearchOptions

    return tuple(SPLIT_OPTIONS) + tuple(f.name for f in dataclasses.fields(TrigSearchOptions))


def _value_paths(data: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in data.items():
        out += _value_paths(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def wbc_override_problem(overrides: tuple[str, ...]) -> str | None:
    """Why a list of `KEY=VALUE` overrides of configs/wbc/b1_z1.toml is wrong (None if not):
    each KEY must be a value of that file (or a [codegen] option, which has defaults)."""
    from robot_stack.codegen import CodegenOptions

    path = repo_configs_dir() / "wbc" / "b1_z1.toml"
    known = _value_paths(Config.load(path).to_dict())
    known += [f"codegen.{f.name}" for f in dataclasses.fields(CodegenOptions)]
    for item in overrides:
        if "=" not in item:
            return f"has {item!r}, which is not of the form KEY=VALUE"
        key = item.split("=", 1)[0].strip()
        if key not in known:
            matches = close_matches(key, known)
            hint = ("; did you mean " + " or ".join(f"'{m}'" for m in matches) + "?") if matches else ""
            return f"has {item!r}, but configs/wbc/b1_z1.toml has no key '{key}'{hint}"
    return None


def _below_half(value: float) -> str | None:
    return None if value < 0.5 else f"must be < 0.5 (a fraction of the range), got {value}"


def _check_box(lo: tuple[float, ...], hi: tuple[float, ...], lo_key: str, hi_key: str) -> None:
    if any(h <= low for low, h in zip(lo, hi)):
        raise ValueError(f"{lo_key} {list(lo)} must be below {hi_key} {list(hi)} in every entry")


class ScenarioFile:
    """`load` of a root settings class: its file configs/scenarios/<SCENARIO>.toml."""

    SCENARIO = ""

    @classmethod
    def load(cls, overrides: Iterable[str] = (), path: str | os.PathLike | None = None) -> tuple[Self, Config]:
        """(settings, Config) of configs/scenarios/<SCENARIO>.toml (or `path`) with `--set`
        overrides; ConfigError for an unknown key in the file or an override, a missing or
        ill-typed value."""
        return load_settings(cls, path if path is not None else scenario_config_path(cls.SCENARIO), overrides)


# -- tables of both B1 + Z1 scenarios (load and door) -------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class OcpSettings:
    """[ocp]: the OCP's name (its generated code's) and discretisation (`Ocp.set_horizon`)."""

    name: str
    N: int = setting(min=1)                       # shooting intervals over T_s
    T_s: float = setting(positive=True)           # s, horizon
    integrator_steps: int = setting(1, min=1)     # RK4 sub-steps per interval


@dataclass(frozen=True, kw_only=True)
class ModelSettings:
    """[model] of the door: the MPC's gravity."""

    gravity_m_s2: float = setting(positive=True)


@dataclass(frozen=True, kw_only=True)
class LoadModelSettings(ModelSettings):
    """[model] of the load: gravity and the MPC's point-mass load."""

    load_mass_kg: float = setting(positive=True)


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
class LoadCostSettings(B1Z1CostSettings):
    """[cost] of the load: the robot's part plus Q_o on the load's position and velocity."""

    q_load_pos: tuple[float, ...] = setting(length=3)     # per m^2
    q_load_vel: tuple[float, ...] = setting(length=3)     # per (m/s)^2


@dataclass(frozen=True, kw_only=True)
class DoorCostSettings(B1Z1CostSettings):
    """[cost] of the door: the robot's part plus Q_o on the door angle and rate."""

    q_alpha: float = setting(positive=True)               # per rad^2
    q_alpha_dot: float = setting(positive=True)           # per (rad/s)^2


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
        _check_box(self.reach_min_m, self.reach_max_m, "bounds.reach_min_m", "bounds.reach_max_m")


@dataclass(frozen=True, kw_only=True)
class LoadBoundsSettings(B1Z1BoundsSettings):
    """[bounds] of the load, with the joint-limit rows (joint_limits.py)."""

    soft_l2: float = setting(positive=True)               # l2 price of the friction slack
    joint_limits: bool = True                             # false: no torque / base-pose rows
    torque_limit_scale: float = setting(positive=True)    # |tau| <= scale * URDF effort
    leg_joint_margin_rad: float = setting(min=0.0)        # rad inside each leg joint's range
    base_box_search: tuple[float, ...] = setting(length=6)  # m, m, m, rad, rad, rad: base-pose box search caps
    limits_l1: float = setting(min=0.0)                   # l1 price of the limits' shared slack
    limits_l2: float = setting(positive=True)             # l2 price of the limits' shared slack


@dataclass(frozen=True, kw_only=True)
class DoorBoundsSettings(B1Z1BoundsSettings):
    """[bounds] of the door, with the soft door-angle box."""

    soft_l2: float = setting(min=0.0)                     # l2 price of a soft row's slack
    alpha_min_rad: float                                  # rad, soft
    alpha_max_rad: float                                  # rad, soft
    shared_slacks: bool = True                            # one slack per block; false: one per row


@dataclass(frozen=True, kw_only=True)
class B1Z1ClosedLoopSettings:
    """[closed_loop] both objects have (`drive_loop`)."""

    mpc_rate_hz: float = setting(positive=True)           # Hz, RTI steps
    wbc_rate_hz: float = setting(positive=True)           # Hz, whole-body QP ticks
    state_source: str = setting(choices=("ground_truth", "estimator"))   # the robot state the controllers see
    fall_height_tolerance_m: float = setting(positive=True)  # m, |base z - initial| above this is a fall
    settle_s: float = setting(min=0.0)                    # s, no error samples before


@dataclass(frozen=True, kw_only=True)
class LoadClosedLoopSettings(B1Z1ClosedLoopSettings):
    """[closed_loop] of the load, with its set points (offsets from the initial load position)."""

    height_reference: Rows2 = setting(min_length=1)       # [start time s, dz m] rows, world z
    lateral_reference: Rows2 = setting(min_length=1)      # [start time s, dy m] rows, world y
    plant_rate_hz: float | None = setting(None, positive=True)  # Hz; not read (the plant steps at its scene's timestep)


@dataclass(frozen=True, kw_only=True)
class WbcSettings:
    """[wbc]: overrides of configs/wbc/b1_z1.toml (`WholeBodyController.from_config_file`)."""

    overrides: tuple[str, ...] = setting(check=wbc_override_problem)   # "a.b=VALUE" each, keys of that file


@dataclass(frozen=True, kw_only=True)
class CollectSettings:
    """[collect]: training data under the nominal MPC."""

    duration_s: float = setting(positive=True)            # s per task


@dataclass(frozen=True, kw_only=True)
class LoadCollectSettings(CollectSettings):
    """[collect] of the load: its height sweep (replaces closed_loop.height_reference)."""

    height_reference: Rows2 = setting(min_length=1)       # [start time s, dz m] rows


@dataclass(frozen=True, kw_only=True)
class DoorCollectSettings(CollectSettings):
    """[collect] of the door: its angle reference (the form of reference.points)."""

    points: Rows2 = setting(min_length=1, increasing=True)  # [time s, angle rad] rows


@dataclass(frozen=True, kw_only=True)
class AdaptationSettings:
    """[adaptation]: the KalmanAdapter of the learned controllers."""

    sigma_q: float = setting(positive=True)               # random-walk variance of K per MPC tick
    sigma_r: float = setting(positive=True)               # measurement variance of y (object's acceleration unit^2)
    innovation_gate_std: float = setting(0.0, min=0.0)    # predicted std of y beyond which K is kept; 0: off


@dataclass(frozen=True, kw_only=True)
class TrainingSettings:
    """[training]: the learned error models (controllers.trained_model)."""

    n_frequencies: int = setting(min=1)                   # multi-task / single-task trig features
    singletask_task: str                                  # the single-task model's task (one of training_tasks)
    nn_features: int = setting(min=1)                     # the neural network's linear features
    nn_iter: int = setting(min=1)                         # its training iterations
    multitask: dict[str, Any] = setting(default_factory=dict, keys=multitask_option_names)  # fit_multitask options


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

    def __post_init__(self) -> None:
        if self.training.singletask_task not in self.training_tasks:
            raise ValueError(f"training.singletask_task {self.training.singletask_task!r} is not one of "
                             f"training_tasks {list(self.training_tasks)}")


# -- b1_z1_load ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class SinExpSettings:
    """[sin_exp] of the load: the paper's Table III protocol (sin_exp.py)."""

    task: str                                             # the task file whose (a, b) are overridden
    training_ab: Rows2 = setting(min_length=1)            # [a N, b N] rows of the training tasks
    test_ab: Rows2 = setting(min_length=1)                # [a N, b N] rows of the test tasks
    multitask_tasks: int = setting(min=1)                 # multi-task models train on the first this many
    nn_tasks: int = setting(min=1)                        # the neural networks on the first this many
    nn_hidden: tuple[int, ...] = setting(min_length=1, min=1)  # tanh layer widths
    nn_iter: int = setting(min=1)                         # training iterations
    models_dir: str
    tasks_dir: str
    max_collect_speed_m_s: float = setting(positive=True)  # m/s, collected samples end where |load vz| exceeds it

    def __post_init__(self) -> None:
        for key in ("multitask_tasks", "nn_tasks"):
            if getattr(self, key) > len(self.training_ab):
                raise ValueError(f"sin_exp.{key} = {getattr(self, key)} but training_ab lists "
                                 f"{len(self.training_ab)} tasks")


@dataclass(frozen=True, kw_only=True)
class LoadScenarioSettings(B1Z1ScenarioSettings):
    """configs/scenarios/b1_z1_load.toml."""

    SCENARIO = "b1_z1_load"

    default_task: str = "load_sin_w2"
    model: LoadModelSettings
    cost: LoadCostSettings
    bounds: LoadBoundsSettings
    closed_loop: LoadClosedLoopSettings
    collect: LoadCollectSettings
    sin_exp: SinExpSettings | None = None                 # only the sin_exp protocol reads it


# -- b1_z1_door ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class DoorSettings:
    """[door]: the MPC's nominal door (no stiffness, damping or friction)."""

    inertia_kg_m2: float = setting(positive=True)         # about the hinge
    hinge_side: str = setting(choices=("left", "right"))  # side of the handle the hinge is on
    handle_standoff_m: float = setting(positive=True)     # m, hinge axis beyond the handle
    handle_lever_m: float = setting(positive=True)        # m, hinge axis to the side of the handle


@dataclass(frozen=True, kw_only=True)
class DoorPlantSettings:
    """[plant]: the plant's start posture (the arm stretched to the handle)."""

    arm_home: dict[str, float] = setting(keys=ARM_JOINTS)  # rad by arm joint name


@dataclass(frozen=True, kw_only=True)
class DoorReferenceSettings:
    """[reference]: the desired door angle, piecewise linear, held after the last point."""

    points: Rows2 = setting(min_length=1, increasing=True)  # [time s, angle rad] rows
    paper_target_rad: float | None = None                 # rad, for the record (not read)


@dataclass(frozen=True, kw_only=True)
class DoorGroundTruthSettings:
    """[ground_truth]: the ground-truth controller's error model."""

    coulomb_smoothing_rad_s: float = setting(positive=True)  # rad/s, tanh smoothing of the friction sign


@dataclass(frozen=True, kw_only=True)
class DoorScenarioSettings(B1Z1ScenarioSettings):
    """configs/scenarios/b1_z1_door.toml."""

    SCENARIO = "b1_z1_door"

    default_task: str = "door_friction_2p5kg"
    model: ModelSettings
    door: DoorSettings
    plant: DoorPlantSettings
    reference: DoorReferenceSettings
    cost: DoorCostSettings
    bounds: DoorBoundsSettings
    closed_loop: B1Z1ClosedLoopSettings
    collect: DoorCollectSettings
    ground_truth: DoorGroundTruthSettings

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.bounds.alpha_min_rad < self.bounds.alpha_max_rad:
            raise ValueError(f"bounds.alpha_min_rad {self.bounds.alpha_min_rad} must be below "
                             f"bounds.alpha_max_rad {self.bounds.alpha_max_rad}")


# -- ballbot ------------------------------------------------------------------------------------------------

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
    smoothness: float = setting(positive=True, check=_below_half)  # soft clip's knee, fraction of the range
    domain: bool = True                                   # fade outside the training inputs' box
    domain_margin: float = setting(min=0.0)
    domain_min_width: float = setting(positive=True)      # rad, rad/s, m/s: the narrowest box side
    domain_softness: float = setting(positive=True, check=_below_half)  # fade width, fraction of the box side


@dataclass(frozen=True, kw_only=True)
class LearningSettings:
    """[learning] of the ballbot: training and the Kalman adaptation."""

    n_frequencies: int = setting(min=1)
    sigma_q: float = setting(min=0.0)                     # Kalman random-walk variance per MPC tick
    sigma_q_per_model: dict[str, float] = setting(default_factory=dict, keys=BALLBOT_LEARNED, min=0.0)
    sigma_r_mode: str = setting("measurement", choices=("measurement", "fixed"))
    sigma_r: float = setting(positive=True)               # (m/s^2)^2, the "fixed" measurement variance
    sigma_r_min: float = setting(positive=True)           # (m/s^2)^2, floor of the "measurement" one
    estimate_sigma_r: bool = False                        # sigma_r from the first sigma_r_batch samples
    sigma_r_batch: int = setting(50, min=2)
    train_stride: int = setting(1, min=1)                 # train on every n-th collected sample
    accel_window: int = setting(min=2)                    # plant steps per error sample
    guard: GuardSettings
    multitask: dict[str, Any] = setting(default_factory=dict, keys=multitask_option_names)  # fit_multitask options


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


# -- by name ------------------------------------------------------------------------------------------------

SETTINGS: dict[str, type] = {
    "b1_z1_load": LoadScenarioSettings,
    "b1_z1_door": DoorScenarioSettings,
    "ballbot": BallbotScenarioSettings,
}


def scenario_config_path(name: str) -> os.PathLike:
    """configs/scenarios/<name>.toml of this checkout."""
    return repo_configs_dir() / "scenarios" / f"{name}.toml"


def scenario_settings(name: str, overrides: Iterable[str] = ()) -> tuple[Any, Config]:
    """(settings, Config) of scenario `name` (a key of SETTINGS) with `--set` overrides."""
    if name not in SETTINGS:
        raise ValueError(f"no settings for scenario {name!r}; known: {sorted(SETTINGS)}")
    return SETTINGS[name].load(overrides)
