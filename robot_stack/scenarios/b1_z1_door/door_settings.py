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


def _probability(value: float) -> str | None:
    return None if 0.0 < value < 1.0 else f"must be a probability in (0, 1), got {value}"


def _level_or_off(value: float) -> str | None:
    return None if 0.0 <= value < 1.0 else f"must be 0 (off) or a level in (0, 1), got {value}"


@dataclass(frozen=True, kw_only=True)
class DoorStopSettings:
    """[mpc.door_stop]: an upper limit on the door angle, offset_deg above the reference's largest
    angle (the target): a physical stop in the plant's scene (the hinge's joint range) and the
    same limit as a soft MPC row `door_stop` (alpha + backoff_k <= alpha_stop on stages 0..N-1,
    backoff_k a per-stage parameter, zero unless [mpc.cautious] is on). Off by default: the
    scene, the OCP and every closed loop are then those without it."""

    enabled: bool = False
    offset_deg: float = setting(3.0, positive=True)       # deg above the target angle


@dataclass(frozen=True, kw_only=True)
class CautiousSettings:
    """[mpc.cautious]: the door-stop row backed off by beta * std of the door angle per stage,
    beta = Phi^-1(level), the std propagated along the RTI iterate from the error model's
    coefficient covariance P (robot_stack.mpc.uncertainty_propagation.HorizonPropagation): the
    Kalman adapter's posterior P for an adapting controller, else constant_variance per feature
    (the nominal model's one constant feature: Var(e) = constant_variance at every stage).
    Enabling it enables [mpc.door_stop]. The controllers multitask_cautious and
    nominal_cautious switch it on (with the defaults below, chosen on the training tasks)."""

    enabled: bool = False
    # chosen on the training tasks (robot-stack experiment door-stop-selection --seeds 2, 1.6 kg, 5.35 kg,
    # human): no stop violation at any level of 0.8/0.9/0.95/0.99, summed median RMSE 1.737/1.727/1.722/
    # 1.710 deg; the constant variance is the chosen level's median adapter variance phi' P phi after 1 s
    level: float = setting(0.99, check=_probability)     # one-sided chance level of the stop row (beta 2.326)
    constant_variance: float = setting(0.01952, min=0.0)  # (rad/s^2)^2, Var(e) of a controller that does not
                                                          # adapt (0: its model's prior variances)
    inflation_level: float = setting(0.0, check=_level_or_off)  # the adapter's inflation_level for a cautious
                                                          # controller (0: off, the paper's filter)
    mode: str = setting("joint", choices=("joint", "independent"))   # the propagation's mode
    max_backoff_deg: float = setting(3.0, min=0.0)        # deg, the back-off's cap (the open-loop std grows
                                                          # ~ T^2 / 2 std(e) over the horizon; a broad prior
                                                          # P would move the bound arbitrarily far)


@dataclass(frozen=True, kw_only=True)
class DoorMpcSettings:
    """[mpc]: options of the door's MPC beyond the paper's (none in the scenario file: the
    defaults here keep its closed loop, and the config hash of its experiment records, as they
    are; select them with --set mpc.cautious.enabled=true etc.)."""

    door_stop: DoorStopSettings = setting(default_factory=DoorStopSettings)
    cautious: CautiousSettings = setting(default_factory=CautiousSettings)

    @property
    def stop_enabled(self) -> bool:
        return self.door_stop.enabled or self.cautious.enabled


@dataclass(frozen=True, kw_only=True)
class DoorScenarioSettings(B1Z1ScenarioSettings):
    """configs/scenarios/b1_z1_door.toml: the shared tables with the door's nominal model, the
    plant's start posture, the angle reference, its cost, bounds, collection reference and the
    ground-truth controller's smoothing; [mpc] (defaults in DoorMpcSettings, not in the file):
    the door stop and the cautious back-off."""

    SCENARIO = "b1_z1_door"

    door: DoorSettings
    plant: DoorPlantSettings
    reference: DoorReferenceSettings
    cost: DoorCostSettings
    bounds: DoorBoundsSettings
    collect: DoorCollectSettings
    ground_truth: DoorGroundTruthSettings
    mpc: DoorMpcSettings = setting(default_factory=DoorMpcSettings)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.bounds.alpha_min_rad < self.bounds.alpha_max_rad:
            raise ValueError(f"bounds.alpha_min_rad {self.bounds.alpha_min_rad} must be below "
                             f"bounds.alpha_max_rad {self.bounds.alpha_max_rad}")
        span = self.reference.points[-1][0] - self.reference.points[0][0]
        if self.reference.period_s > 0.0 and not self.reference.period_s > span:
            raise ValueError(f"reference.period_s {self.reference.period_s} must be 0 or longer than the span of "
                             f"reference.points ({span} s)")
