"""End-effector target trajectories of the ballbot scenario ([trajectories] in its config).

Each trajectory is piecewise constant: rows [t_start_s, x, y, z] (world frame, m). The
seven training trajectories each excite one degree of freedom; `test` is unseen in training.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from robot_stack.config import ConfigError
from robot_stack.scenarios.ballbot.ballbot_settings import TrajectoriesSettings


class TargetTrajectory:
    """Piecewise-constant end-effector targets; `at(t)` for scalar or array times [s]."""

    def __init__(self, name: str, rows: Sequence[Sequence[float]]) -> None:
        table = np.asarray(rows, dtype=float)
        if table.ndim != 2 or table.shape[1] != 4 or table.shape[0] == 0:
            raise ValueError(f"trajectory {name!r}: targets must be rows [t, x, y, z], got shape {table.shape}")
        if not np.all(np.isfinite(table)) or np.any(np.diff(table[:, 0]) <= 0):
            raise ValueError(f"trajectory {name!r}: times must be finite and increasing")
        self.name = name
        self.starts = table[:, 0]
        self.targets = table[:, 1:4]

    def at(self, t) -> np.ndarray:
        """Targets (3,) for a scalar t or (n, 3) for an array of times."""
        idx = np.clip(np.searchsorted(self.starts, np.asarray(t, float), side="right") - 1, 0, len(self.starts) - 1)
        return self.targets[idx]


def trajectory_names(trajectories: TrajectoriesSettings) -> tuple[list[str], str]:
    """(training names, test name) of [trajectories]."""
    return list(trajectories.training), trajectories.test


def load_trajectory(trajectories: TrajectoriesSettings, name: str) -> TargetTrajectory:
    """The trajectory `name` of [trajectories]; ConfigError naming the known ones otherwise."""
    if name not in trajectories.named:
        training, test = trajectory_names(trajectories)
        raise ConfigError(f"[trajectories] has no trajectory {name!r}; known: {training + [test]}")
    return TargetTrajectory(name, trajectories.named[name].targets)
