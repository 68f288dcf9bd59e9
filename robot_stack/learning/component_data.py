"""Per-component training data: targets of one error component, scaled to unit RMS."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from robot_stack.learning.splits import Split, task_splits
from robot_stack.learning.task_data import TaskData


# The split options of every fit and their defaults: one block split per task (paper Eq. 3), its
# D_t the whole training half or context_size samples drawn from it (with all of them the
# posterior forgets the prior and the prior variances are not identified; the paper gives no
# size); few_shot_weight > 0 adds the few-shot splits (an extension). They enter every cached model's
# training key (model_cache.training_key), so changing a default retrains instead of reusing.
SPLIT_DEFAULTS: dict = {"n_blocks": 10, "context_size": None, "few_shot_sizes": (2, 5, 10), "few_shot_weight": 0.0}
SPLIT_OPTIONS = tuple(SPLIT_DEFAULTS)


@dataclass
class ComponentData:
    """z and scaled y of every task for component j; y_true = y_scaled * y_scale."""

    z: list[np.ndarray]
    y: list[np.ndarray]
    y_scale: float
    splits: list[list[Split]]

    @property
    def z_all(self) -> np.ndarray:
        return np.vstack(self.z)


def component_data(tasks: Sequence[TaskData], j: int, seed: int, n_blocks: int = SPLIT_DEFAULTS["n_blocks"],
                   few_shot_sizes: Sequence[int] = SPLIT_DEFAULTS["few_shot_sizes"],
                   few_shot_weight: float = SPLIT_DEFAULTS["few_shot_weight"],
                   context_size: int | None = SPLIT_DEFAULTS["context_size"]) -> ComponentData:
    """Data of component j with seeded splits (the same splits for every component of a task);
    the defaults (SPLIT_DEFAULTS) are paper Eq. 3: one training/validation split per task."""
    y = [t.y[:, j] for t in tasks]
    rms = float(np.sqrt(np.mean(np.concatenate(y) ** 2)))
    scale = rms if rms > 0 else 1.0
    splits = [task_splits(t, n_blocks, few_shot_sizes, few_shot_weight, np.random.default_rng([seed, m]),
                          context_size) for m, t in enumerate(tasks)]
    return ComponentData(z=[t.z for t in tasks], y=[v / scale for v in y], y_scale=scale, splits=splits)


def check_positive_int(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)




def pop_split_options(options: dict) -> tuple[dict, dict]:
    """Separate the split options (see `component_data`) from the rest of a keyword dict."""
    rest = dict(options)
    split = {k: rest.pop(k) for k in SPLIT_OPTIONS if k in rest}
    return split, rest
