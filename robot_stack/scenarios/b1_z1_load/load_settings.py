"""Typed settings of configs/scenarios/b1_z1_load.toml (see robot_stack/scenarios/scenario_file.py)."""
from __future__ import annotations

from dataclasses import dataclass

from robot_stack.config import setting
from robot_stack.scenarios.b1_z1.settings import (B1Z1BoundsSettings, B1Z1ClosedLoopSettings, B1Z1CostSettings,
                                                 B1Z1ScenarioSettings, CollectSettings, ModelSettings)
from robot_stack.scenarios.scenario_file import Rows2


@dataclass(frozen=True, kw_only=True)
class LoadModelSettings(ModelSettings):
    """[model] of the load: gravity and the MPC's point-mass load."""

    load_mass_kg: float = setting(positive=True)


@dataclass(frozen=True, kw_only=True)
class LoadCostSettings(B1Z1CostSettings):
    """[cost] of the load: the robot's part plus Q_o on the load's position and velocity."""

    q_load_pos: tuple[float, ...] = setting(length=3)     # per m^2
    q_load_vel: tuple[float, ...] = setting(length=3)     # per (m/s)^2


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
class LoadClosedLoopSettings(B1Z1ClosedLoopSettings):
    """[closed_loop] of the load, with its set points (offsets from the initial load position)."""

    height_reference: Rows2 = setting(min_length=1)       # [start time s, dz m] rows, world z
    lateral_reference: Rows2 = setting(min_length=1)      # [start time s, dy m] rows, world y
    plant_rate_hz: float | None = setting(None, positive=True)  # Hz; not read (the plant steps at its scene's timestep)


@dataclass(frozen=True, kw_only=True)
class LoadCollectSettings(CollectSettings):
    """[collect] of the load: its height sweep (replaces closed_loop.height_reference)."""

    height_reference: Rows2 = setting(min_length=1)       # [start time s, dz m] rows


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
    """configs/scenarios/b1_z1_load.toml: the shared tables with the load's model, cost, bounds
    (with the joint limits), set points and collection sweep, and the Table III protocol."""

    model: LoadModelSettings
    cost: LoadCostSettings
    bounds: LoadBoundsSettings
    closed_loop: LoadClosedLoopSettings
    collect: LoadCollectSettings
    sin_exp: SinExpSettings | None = None                 # only the sin_exp protocol reads it

    SCENARIO = "b1_z1_load"
