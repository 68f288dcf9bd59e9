"""Task data: the error measurements of one task, and the file that holds them.

A task's data are N samples of input locations z (N, d) and measured errors
y (N,) or (N, n_e), in time order, with optional sample times t (N,) in seconds.

File format (`.npz`, one file per task; written by `save`, read by `load`):

    format          "robot_stack.task_data"  (string)
    format_version  1                        (int)
    name            task name                (string)
    z               float64 (N, d)           input locations
    y               float64 (N, n_e)         measured errors y = x_dot_measured - f_n(x, u)
    t               float64 (N,)             sample times [s] (0, 1, 2 ... when unknown)
    input_names     d strings                names of the z columns (e.g. "load_z")
    output_names    n_e strings              names of the y columns (e.g. "load_acc_z")
    train_mask      bool (N,), optional      a user-given training split (True = train)
    meta_json       str, optional            `meta` as JSON (who collected it, how: scenario,
                                             controller, seed, the task's fingerprint)
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

FILE_FORMAT = "robot_stack.task_data"
FILE_VERSION = 1


def _finite_2d(name: str, a: np.ndarray, where: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2:
        raise ValueError(f"{where}: {name} must be 1-D or 2-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        raise ValueError(f"{where}: {name} contains {bad} NaN or inf values")
    return a


@dataclass
class TaskData:
    """Measured errors of one task: z (N, d), y (N,) or (N, n_e), name, optional t, names, split."""

    z: np.ndarray
    y: np.ndarray
    name: str
    t: np.ndarray | None = None
    input_names: list[str] | None = None
    output_names: list[str] | None = None
    train_mask: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"task {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("name must be a non-empty string")
        self.z = _finite_2d("z", self.z, where)
        self.y = _finite_2d("y", self.y, where)
        n = self.z.shape[0]
        if n == 0:
            raise ValueError(f"{where} is empty (z has no rows)")
        if self.y.shape[0] != n:
            raise ValueError(f"{where}: z has {n} rows but y has {self.y.shape[0]}")
        self.t = np.arange(n, dtype=float) if self.t is None else np.asarray(self.t, dtype=float).ravel()
        if self.t.shape != (n,):
            raise ValueError(f"{where}: t must have {n} entries, got {self.t.shape}")
        if not np.all(np.isfinite(self.t)):
            raise ValueError(f"{where}: t contains NaN or inf")
        d, n_e = self.z.shape[1], self.y.shape[1]
        self.input_names = list(self.input_names) if self.input_names else [f"z{i}" for i in range(d)]
        self.output_names = list(self.output_names) if self.output_names else [f"e{j}" for j in range(n_e)]
        if len(self.input_names) != d:
            raise ValueError(f"{where}: input_names has {len(self.input_names)} names for {d} columns of z")
        if len(self.output_names) != n_e:
            raise ValueError(f"{where}: output_names has {len(self.output_names)} names for {n_e} columns of y")
        if self.train_mask is not None:
            mask = np.asarray(self.train_mask, dtype=bool).ravel()
            if mask.shape != (n,):
                raise ValueError(f"{where}: train_mask must have {n} entries, got {mask.shape}")
            if not mask.any() or mask.all():
                raise ValueError(f"{where}: train_mask must mark some samples for training and some for validation")
            self.train_mask = mask

    @property
    def n_samples(self) -> int:
        return self.z.shape[0]

    @property
    def input_dim(self) -> int:
        return self.z.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.y.shape[1]

    def save(self, path: str | os.PathLike) -> None:
        """Write this task to `path` in the format of the module docstring."""
        arrays = dict(format=np.array(FILE_FORMAT), format_version=np.array(FILE_VERSION),
                      name=np.array(self.name), z=self.z, y=self.y, t=self.t,
                      input_names=np.array(self.input_names), output_names=np.array(self.output_names))
        if self.train_mask is not None:
            arrays["train_mask"] = self.train_mask
        if self.meta:
            arrays["meta_json"] = np.array(json.dumps(self.meta, sort_keys=True, default=str))
        with open(path, "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "TaskData":
        """Read a task file; a ValueError naming the file for anything foreign or broken."""
        try:
            with np.load(path, allow_pickle=False) as f:
                data = {k: f[k] for k in f.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable task-data file ({exc})") from exc
        if str(data.get("format", "")) != FILE_FORMAT:
            raise ValueError(f"{path}: not a robot_stack task-data file (format field missing or foreign)")
        version = int(data["format_version"])
        if version != FILE_VERSION:
            raise ValueError(f"{path}: task-data format version {version}; this library reads {FILE_VERSION}")
        for key in ("name", "z", "y"):
            if key not in data:
                raise ValueError(f"{path}: missing field {key!r}")
        try:
            meta = json.loads(str(data["meta_json"])) if "meta_json" in data else {}
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: field 'meta_json' is not JSON ({exc})") from exc
        return cls(z=data["z"], y=data["y"], name=str(data["name"]), t=data.get("t"),
                   input_names=[str(s) for s in data.get("input_names", [])] or None,
                   output_names=[str(s) for s in data.get("output_names", [])] or None,
                   train_mask=data.get("train_mask"), meta=meta if isinstance(meta, dict) else {})


def check_tasks(tasks: Sequence[TaskData], argument: str = "tasks") -> list[TaskData]:
    """Validate a list of tasks for joint training: non-empty, same d and n_e, unique names."""
    if isinstance(tasks, TaskData):
        tasks = [tasks]
    tasks = list(tasks)
    if not tasks:
        raise ValueError(f"{argument} is empty: at least one task is needed")
    for t in tasks:
        if not isinstance(t, TaskData):
            raise ValueError(f"{argument} must contain TaskData objects, got {type(t).__name__}")
    d, n_e = tasks[0].input_dim, tasks[0].n_outputs
    for t in tasks[1:]:
        if t.input_dim != d:
            raise ValueError(f"{argument}: task {t.name!r} has input dimension {t.input_dim}, "
                             f"task {tasks[0].name!r} has {d}")
        if t.n_outputs != n_e:
            raise ValueError(f"{argument}: task {t.name!r} has {t.n_outputs} outputs, "
                             f"task {tasks[0].name!r} has {n_e}")
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise ValueError(f"{argument}: task names must be unique, got {names}")
    return tasks
