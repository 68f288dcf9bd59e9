"""Typed settings of configs/scenarios/b1_z1_door.toml (see robot_stack/scenarios/scenario_file.py)."""
from __future__ import annotations

from dataclasses import dataclass

from robot_stack.config import setting
from robot_stack.scenarios.b1_z1.settings import (B1Z1BoundsSettings, B1Z1CostSettings,
                                                 B1Z1ScenarioSettings, CollectSettings)
from robot_stack.scenarios.scenario_file import ARM_JOINTS, Rows2


@dataclass(frozen=True, kw_only=True)
class DoorCostSettings(B1Z1CostSettings):
    """[cost] of the door: the robot's part plus Q_o on the door angle and rate."""

    q_alpha: float = setting(positive=True)               # per rad^2
    q_alpha_dot: float = setting(positive=True)           # per (rad/s)^2


@dataclass(frozen=True, kw_only=True)
class DoorBoundsSettings(B1Z1BoundsSettings):
    """[bounds] of the door, with the soft door-angle box."""

    soft_l2: float = setting(min=0.0)                     # l2 price of a soft row's slack
    alpha_min_rad: float                                  # rad, soft
    alpha_max_rad: float                                  # rad, soft
    shared_slacks: bool = True                            # one slack per block; false: one per row


@dataclass(frozen=True, kw_only=True)
class DoorCollectSettings(CollectSettings):
    """[collect] of the door: its angle reference (the form of reference.points)."""

    points: Rows2 = setting(min_length=1, increasing=True)  # [time s, angle rad] rows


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
    """[reference]: the desired door angle, piecewise linear, held after the last point; with
    period_s > 0 the points repeat every period_s seconds instead (the last joined linearly to
    the first of the next period: open -> closed -> open ...)."""

    points: Rows2 = setting(min_length=1, increasing=True)  # [time s, angle rad] rows
    paper_target_rad: float | None = None                 # rad, for the record (not read)
    period_s: float = setting(0.0, min=0.0)               # s; 0: no repetition (held after the last point)


@dataclass(frozen=True, kw_only=True)
class DoorGroundTruthSettings:
    """[ground_truth]: the ground-truth controller's error model."""

    coulomb_smoothing_rad_s: float = setting(positive=True)  # rad/s, tanh smoothing of the friction sign


@dataclass(frozen=True, kw_only=True)
class DoorScenarioSettings(B1Z1ScenarioSettings):
    """configs/scenarios/b1_z1_door.toml: the shared tables with the door's nominal model, the
    plant's start posture, the angle reference, its cost, bounds, collection reference and the
    ground-truth controller's smoothing."""

    SCENARIO = "b1_z1_door"

    door: DoorSettings
    plant: DoorPlantSettings
    reference: DoorReferenceSettings
    cost: DoorCostSettings
    bounds: DoorBoundsSettings
    collect: DoorCollectSettings
    ground_truth: DoorGroundTruthSettings

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.bounds.alpha_min_rad < self.bounds.alpha_max_rad:
            raise ValueError(f"bounds.alpha_min_rad {self.bounds.alpha_min_rad} must be below "
                             f"bounds.alpha_max_rad {self.bounds.alpha_max_rad}")
        span = self.reference.points[-1][0] - self.reference.points[0][0]
        if self.reference.period_s > 0.0 and not self.reference.period_s > span:
            raise ValueError(f"reference.period_s {self.reference.period_s} must be 0 or longer than the span of "
                             f"reference.points ({span} s)")
