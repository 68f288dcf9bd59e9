"""Typed gait settings (`[gait]` of a TOML file), checked when a program starts.

A gait is a periodic pattern of lift-offs: foot i lifts off at gait phase
`phase_offsets[i]` (a fraction of `period_s`), swings for `(1 - duty_factor) * period_s`
and stays in stance for the rest of the period. "stand" keeps every foot down and needs
only `feet` and the (zero) velocity limits; "trot" needs the timing keys and two groups of
feet half a period apart (diagonal pairs on a quadruped).

`read_gait_settings` / `load_gait_settings` fill `GaitSettings` from a table and check it
against the MPC's stage length (and a base-velocity command, if given); every problem is
a ConfigError naming the file and the dotted key.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Iterable, Sequence

from robot_stack.config import Config, ConfigError, read_settings, setting

GAIT_NAMES = ("stand", "trot")
#: Keys a trot needs that a stand may leave out.
TROT_KEYS = ("period_s", "duty_factor", "swing_height_m", "phase_offsets", "transition_s", "foothold")


def _fractions_problem(values: tuple[float, ...]) -> str | None:
    bad = [v for v in values if not 0.0 <= v < 1.0]
    return f"must be fractions of a period in [0, 1), got {list(values)}" if bad else None


def _unique_problem(values: tuple[str, ...]) -> str | None:
    return f"must name each foot once, got {list(values)}" if len(set(values)) != len(values) else None


@dataclass(frozen=True, kw_only=True)
class FootholdSettings:
    """[gait.foothold]: the Raibert foothold rule (footholds.raibert_foothold)."""

    k_v_s: float = setting(min=0.0)        # s, gain on the velocity error v - v_cmd (m per m/s)
    capture_point: bool = False            # add sqrt(h / g) * (v - v_cmd) (h: base height, g: gravity)


@dataclass(frozen=True, kw_only=True)
class GaitSettings:
    """[gait]: one gait (see the module docstring for the phase convention)."""

    name: str = setting(choices=GAIT_NAMES)
    feet: tuple[str, ...] = setting(min_length=1, check=_unique_problem)  # foot frames, order of every array
    period_s: float | None = setting(None, positive=True)       # s, one gait cycle
    duty_factor: float | None = setting(None, positive=True, max=1.0)  # stance fraction of a period per foot
    swing_height_m: float | None = setting(None, min=0.0)       # m, apex above the higher end of a swing
    swing_xy_delay: float = setting(0.0, min=0.0, max=0.45)      # swing fraction at each end moving only vertically
    touchdown_depth_m: float = setting(0.0, min=0.0, max=0.05)   # m, the swing ends this far below the ground
    phase_offsets: tuple[float, ...] | None = setting(None, check=_fractions_problem)  # lift-off phase per foot
    transition_s: float | None = setting(None, min=0.0)         # s, lead time of a start / stop command
    max_vx_m_s: float = setting(min=0.0)     # m/s, |forward base velocity command| (heading frame)
    max_vy_m_s: float = setting(min=0.0)     # m/s, |lateral base velocity command| (heading frame)
    max_wz_rad_s: float = setting(min=0.0)   # rad/s, |yaw rate command|
    foothold: FootholdSettings | None = None

    @property
    def walks(self) -> bool:
        """True for a gait that lifts feet (not "stand")."""
        return self.name != "stand"

    @property
    def swing_s(self) -> float:
        """s, duration of one swing (0 for a stand)."""
        return (1.0 - self.duty_factor) * self.period_s if self.walks else 0.0

    @property
    def stance_s(self) -> float:
        """s, duration of one stance of a walking gait (inf for a stand)."""
        return self.duty_factor * self.period_s if self.walks else math.inf


def flight_phase(offsets: Sequence[float], duty_factor: float) -> float | None:
    """A gait phase (fraction of a period) at which no foot is in stance, or None.

    Foot i swings over phases [offsets[i], offsets[i] + 1 - duty_factor) (mod 1); the
    stance set only changes at those ends, so checking each end and each midpoint between
    consecutive ends covers the whole cycle."""
    swing = 1.0 - duty_factor
    ends = sorted({o % 1.0 for o in offsets} | {(o + swing) % 1.0 for o in offsets})
    candidates = list(ends) + [(a + b) / 2 for a, b in zip(ends, ends[1:] + [ends[0] + 1.0])]
    for phase in sorted(c % 1.0 for c in candidates):
        if all((phase - o) % 1.0 < swing for o in offsets):
            return phase
    return None


def gait_problem(gait: GaitSettings, mpc_stage_s: float) -> tuple[str, str] | None:
    """(key, what is wrong) for the first problem of `gait` given the MPC's stage length
    `mpc_stage_s` (s), or None. Keys are relative to the gait's table."""
    if not (math.isfinite(mpc_stage_s) and mpc_stage_s > 0):
        raise ValueError(f"mpc_stage_s must be a positive number of seconds, got {mpc_stage_s!r}")
    if not gait.walks:
        return None
    for key in TROT_KEYS:
        if getattr(gait, key) is None:
            return key, f"is missing (a {gait.name} needs it)"
    if gait.duty_factor >= 1.0:
        return "duty_factor", f"must be < 1 for a {gait.name} (a foot must swing), got {gait.duty_factor}"
    if len(gait.phase_offsets) != len(gait.feet):
        return "phase_offsets", (f"must have one entry per foot of 'feet' ({len(gait.feet)}), "
                                 f"got {len(gait.phase_offsets)}")
    if gait.name == "trot":
        groups = sorted(set(gait.phase_offsets))
        sizes = [gait.phase_offsets.count(g) for g in groups]
        if len(groups) != 2 or not math.isclose(groups[1] - groups[0], 0.5) or sizes[0] != sizes[1]:
            return "phase_offsets", ("of a trot must put the feet in two equal groups half a period apart "
                                     f"(e.g. [0.5, 0.0, 0.0, 0.5]), got {list(gait.phase_offsets)}")
    phase = flight_phase(gait.phase_offsets, gait.duty_factor)
    if phase is not None:
        return "duty_factor", (f"{gait.duty_factor} leaves no foot in stance at gait phase {phase:.3f} "
                               f"(phase_offsets {list(gait.phase_offsets)})")
    if gait.period_s < 2.0 * mpc_stage_s:
        return "period_s", (f"{gait.period_s} s is shorter than two MPC stages "
                            f"(2 x {mpc_stage_s:.6g} s = {2.0 * mpc_stage_s:.6g} s)")
    if gait.swing_s < mpc_stage_s:
        return "duty_factor", (f"{gait.duty_factor} with period_s {gait.period_s} s gives a swing of "
                               f"{gait.swing_s:.6g} s, shorter than one MPC stage ({mpc_stage_s:.6g} s)")
    return None


def base_velocity_problem(gait: GaitSettings, command: Sequence[float]) -> tuple[str, str] | None:
    """(limit key, what is wrong) if the base-velocity command (vx m/s, vy m/s, wz rad/s;
    heading frame) exceeds the gait's limits or is not finite, else None."""
    if len(command) != 3:
        raise ValueError(f"a base-velocity command is (vx, vy, wz), got {len(command)} entries")
    limits = (("max_vx_m_s", "vx", "m/s"), ("max_vy_m_s", "vy", "m/s"), ("max_wz_rad_s", "wz", "rad/s"))
    for value, (key, what, unit) in zip(command, limits):
        limit = getattr(gait, key)
        if not math.isfinite(value) or abs(value) > limit:
            return key, f"{what} = {value} {unit} is beyond the limit {limit} {unit} of gait {gait.name!r}"
    return None


def check_gait(gait: GaitSettings, table: Config, *, mpc_stage_s: float,
               base_velocity_cmd: Sequence[float] | None = None,
               command_key: str = "base_velocity_cmd") -> None:
    """ConfigError naming the file and the key of `table` (the gait's table) for the first
    problem of `gait_problem`, or of `base_velocity_problem` (the message also names
    `command_key`, where the command came from)."""
    problem = gait_problem(gait, mpc_stage_s)
    if problem is not None:
        key, text = problem
        raise ConfigError(f"{table._where(key)} {text}")
    if base_velocity_cmd is not None:
        problem = base_velocity_problem(gait, tuple(float(v) for v in base_velocity_cmd))
        if problem is not None:
            key, text = problem
            raise ConfigError(f"{table._where(key)}: the command '{command_key}' {text}")


def read_gait_settings(table: Config, *, mpc_stage_s: float, base_velocity_cmd: Sequence[float] | None = None,
                       command_key: str = "base_velocity_cmd") -> GaitSettings:
    """GaitSettings of the `[gait]` table `table`, every value and `check_gait` checked."""
    gait = read_settings(GaitSettings, table)
    check_gait(gait, table, mpc_stage_s=mpc_stage_s, base_velocity_cmd=base_velocity_cmd,
               command_key=command_key)
    return gait


def load_gait_settings(path: str | os.PathLike, *, mpc_stage_s: float, overrides: Iterable[str] = (),
                       table: str = "gait", base_velocity_cmd: Sequence[float] | None = None,
                       command_key: str = "base_velocity_cmd") -> GaitSettings:
    """GaitSettings of the table `table` of the TOML file at `path`, with `--set KEY=VALUE`
    overrides (keys from the file's root, e.g. `gait.period_s=0.4`) applied."""
    cfg = Config.load(path)
    overrides = list(overrides)
    if overrides:
        read_gait_settings(cfg.table(table), mpc_stage_s=mpc_stage_s)   # the file's own errors first
        cfg = cfg.with_overrides(overrides)
    return read_gait_settings(cfg.table(table), mpc_stage_s=mpc_stage_s, base_velocity_cmd=base_velocity_cmd,
                              command_key=command_key)
