"""Cached trained models that know what they were trained on.

A scenario trains an error model on first use and caches it as JSON. Without a record of the
training data the cache goes stale silently: recollect the task data or change the training
settings and the old model keeps being used. `training_key` is a SHA-256 over the training
tasks (name, z, y) and the settings that shaped the fit; `trained_or_cached` stores it in the
model's `info["training_key"]` and retrains when the cached model's key differs (or is
missing: a model cached before keys existed).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from robot_stack.learning.component_data import SPLIT_DEFAULTS
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.task_data import TaskData

KEY_FIELD = "training_key"


def training_key(tasks: Sequence[TaskData], settings: Mapping) -> str:
    """Hex SHA-256 of the tasks' names, input / output names and samples (z, y, in order) and
    of `settings` (JSON-serialisable values: method, seed, the config table of the fit), and of
    the library's default split options (SPLIT_DEFAULTS: a changed default changes every key)."""
    h = hashlib.sha256()
    h.update(json.dumps(settings, sort_keys=True, default=repr).encode())
    h.update(json.dumps({"split_defaults": SPLIT_DEFAULTS}, sort_keys=True, default=repr).encode())
    for t in tasks:
        h.update(json.dumps([t.name, t.input_names and list(t.input_names), t.output_names and list(t.output_names)]).encode())
        for a in (t.z, t.y):
            a = np.ascontiguousarray(a, dtype=float)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
    return h.hexdigest()


def cached_model(path: Path, key: str, say: Callable[[str], None] = lambda s: None) -> ErrorModel | None:
    """The model at `path` if it was trained under `key`, else None (saying why when one exists)."""
    path = Path(path)
    if not path.is_file():
        return None
    model = ErrorModel.load(path)
    stored = model.info.get(KEY_FIELD)
    if stored == key:
        return model
    what = "has no training key (cached by an older version)" if stored is None else \
        f"was trained on other task data or settings (key {str(stored)[:12]}, now {key[:12]})"
    say(f"{path} {what}; retraining")
    return None


def trained_or_cached(path: Path, tasks: Sequence[TaskData], settings: Mapping,
                      train: Callable[[], ErrorModel], say: Callable[[str], None] = lambda s: None) -> ErrorModel:
    """The cached model at `path` if its training key matches (tasks, settings), else
    `train()`'s model, stamped with the key and saved there."""
    key = training_key(tasks, settings)
    model = cached_model(path, key, say)
    if model is not None:
        return model
    model = train()
    model.info[KEY_FIELD] = key
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    say(f"saved {path}")
    return model
