"""Typed settings of a scenario config file (configs/scenarios/<name>.toml): what every scenario shares.

A scenario reads its file once, when it starts, into a frozen dataclass per table (fields named
as the table's keys, units in the key names or beside each field; robot_stack.config's
`read_settings`): `settings, cfg = SomeScenarioSettings.load(overrides)`. A key no dataclass
names, in the file or in a `--set` override, is a ConfigError naming the file and the key with
the keys it could have meant. `cfg` is the same file with the overrides as a raw Config, for
library code that reads a table itself (e.g. `SolverOptions.from_config`).
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Iterable, Self

from robot_stack.config import (Config, ConfigError, check_keys, close_matches, load_settings, repo_configs_dir,
                                setting)


Rows2 = tuple[tuple[float, float], ...]


ARM_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")   # the Z1 arm's joints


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


def check_box(lo: tuple[float, ...], hi: tuple[float, ...], lo_key: str, hi_key: str) -> None:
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


@dataclass(frozen=True, kw_only=True)
class OcpSettings:
    """[ocp]: the OCP's name (its generated code's) and discretisation (`Ocp.set_horizon`)."""

    name: str
    N: int = setting(min=1)                       # shooting intervals over T_s
    T_s: float = setting(positive=True)           # s, horizon
    integrator_steps: int = setting(1, min=1)     # RK4 sub-steps per interval


def scenario_config_path(name: str) -> os.PathLike:
    """configs/scenarios/<name>.toml of this checkout."""
    return repo_configs_dir() / "scenarios" / f"{name}.toml"
