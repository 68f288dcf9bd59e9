"""Physical parameters of the ballbot with a 3-DoF arm: one source for plant and controller.

`BallbotParameters.from_config(cfg)` reads the `[robot]` table of
configs/scenes/ballbot.toml; the MuJoCo scene (sim_bridge.scenes) and the Pinocchio model
(robot_stack.models.robot("ballbot")) are both built from the resulting object.
`perturbed(params, perturbation)` applies a model perturbation (the paper's Sec. IV-B:
offsets on CoMs and masses), for the plant and for a ground-truth controller.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from robot_stack.config import Config, ConfigError, repo_configs_dir


@dataclass(frozen=True)
class LinkParameters:
    """One rigid body: mass [kg], CoM [m] and principal inertia [kg m^2] in its frame."""

    mass: float
    com: tuple[float, float, float]
    diag_inertia: tuple[float, float, float]


@dataclass(frozen=True)
class BallbotParameters:
    """Every physical number of the ballbot (SI units; see configs/scenes/ballbot.toml)."""

    ball_radius: float
    ball_mass: float
    ball_inertia: float
    base: LinkParameters
    base_frame_height: float
    motor_torque_limit: float
    arm_joint_names: tuple[str, ...]
    arm_link_names: tuple[str, ...]
    arm_joint_pos: tuple[tuple[float, float, float], ...]
    arm_axis: tuple[tuple[float, float, float], ...]
    arm_links: tuple[LinkParameters, ...]
    arm_range: tuple[tuple[float, float], ...]
    arm_torque_limit: tuple[float, ...]
    end_effector_pos: tuple[float, float, float]
    end_effector_name: str

    @classmethod
    def from_config(cls, cfg: Config | None = None) -> "BallbotParameters":
        """Read and validate the `[robot]` table (default: configs/scenes/ballbot.toml)."""
        if cfg is None:
            cfg = Config.load(repo_configs_dir() / "scenes" / "ballbot.toml").table("robot")
        ball, base, arm = cfg.table("ball"), cfg.table("base"), cfg.table("arm")
        names = tuple(arm.get("joint_names", type=list))
        n = len(names)
        if n == 0:
            raise ConfigError(f"{arm.source}: key '{arm.path}.joint_names' is empty")

        def rows(key: str, width: int) -> list[list[float]]:
            value = arm.get(key, type=list)
            if len(value) != n:
                raise ConfigError(f"{arm.source}: key '{arm.path}.{key}' must have {n} rows (one per joint)")
            out = []
            for i, row in enumerate(value):
                sub = Config({"row": row}, arm.source, f"{arm.path}.{key}[{i}]")
                out.append(sub.vector("row", length=width))
            return out

        masses = arm.vector("mass", length=n)
        if min(masses) <= 0.0:
            raise ConfigError(f"{arm.source}: key '{arm.path}.mass' must be positive, got {masses}")
        inertias = rows("diag_inertia", 3)
        if min(min(r) for r in inertias) <= 0.0:
            raise ConfigError(f"{arm.source}: key '{arm.path}.diag_inertia' must be positive")
        links = tuple(LinkParameters(m, tuple(c), tuple(i)) for m, c, i in zip(masses, rows("com", 3), inertias))
        base_inertia = base.vector("diag_inertia", length=3)
        if min(base_inertia) <= 0.0:
            raise ConfigError(f"{base.source}: key '{base.path}.diag_inertia' must be positive")
        ranges = rows("range", 2)
        for i, (lo, hi) in enumerate(ranges):
            if not lo < hi:
                raise ConfigError(f"{arm.source}: key '{arm.path}.range[{i}]' must have lower < upper")
        limits = arm.vector("torque_limit", length=n)
        if min(limits) <= 0.0:
            raise ConfigError(f"{arm.source}: key '{arm.path}.torque_limit' must be positive")
        link_names = tuple(arm.get("link_names", type=list))
        if len(link_names) != n:
            raise ConfigError(f"{arm.source}: key '{arm.path}.link_names' must have {n} entries")
        return cls(
            ball_radius=ball.positive("radius"),
            ball_mass=ball.positive("mass"),
            ball_inertia=ball.positive("inertia"),
            base=LinkParameters(base.positive("mass"), tuple(base.vector("com", length=3)), tuple(base_inertia)),
            base_frame_height=base.number("base_frame_height"),
            motor_torque_limit=base.positive("motor_torque_limit"),
            arm_joint_names=names,
            arm_link_names=link_names,
            arm_joint_pos=tuple(tuple(r) for r in rows("joint_pos", 3)),
            arm_axis=tuple(tuple(np.asarray(r) / np.linalg.norm(r)) for r in rows("axis", 3)),
            arm_links=links,
            arm_range=tuple(tuple(r) for r in ranges),
            arm_torque_limit=tuple(limits),
            end_effector_pos=tuple(arm.vector("end_effector_pos", length=3)),
            end_effector_name=arm.string("end_effector_name"),
        )


def _shift(link: LinkParameters, com_offset, mass_offset: float, where: str) -> LinkParameters:
    mass = link.mass + mass_offset
    if mass <= 0.0:
        raise ConfigError(f"{where}: the perturbed mass {mass} kg is not positive")
    return dataclasses.replace(link, mass=mass, com=tuple(np.add(link.com, com_offset)))


def perturbed(params: BallbotParameters, perturbation: Config) -> BallbotParameters:
    """Parameters with a perturbation table applied.

    The table holds sub-tables named `base` or an arm link name, each with optional
    `com_offset` [m, 3] and `mass_offset` [kg]; inertias about the CoM are kept.
    """
    base = params.base
    links = list(params.arm_links)
    for key in perturbation.keys():
        t = perturbation.table(key)
        unknown = set(t.keys()) - {"com_offset", "mass_offset"}
        if unknown:
            raise ConfigError(f"{t.source}: table '{t.path}' has unknown keys {sorted(unknown)}")
        com = t.vector("com_offset", [0.0, 0.0, 0.0], length=3)
        dm = t.number("mass_offset", 0.0)
        where = f"{t.source}: table '{t.path}'"
        if key == "base":
            base = _shift(base, com, dm, where)
        elif key in params.arm_link_names:
            i = params.arm_link_names.index(key)
            links[i] = _shift(links[i], com, dm, where)
        else:
            raise ConfigError(f"{t.source}: table '{t.path}' names no link "
                              f"(expected 'base' or one of {list(params.arm_link_names)})")
    return dataclasses.replace(params, base=base, arm_links=tuple(links))
