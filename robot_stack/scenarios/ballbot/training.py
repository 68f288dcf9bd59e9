"""Learned error models of the ballbot scenario, trained on demand and cached.

`trained_model(settings, kind, out_dir, collect)` returns the offset / singletask / multitask model:
loaded from out_dir/models/ballbot_<kind>.json if it was trained on the current task files
and settings (its training key), else trained from the task files in out_dir/tasks/ballbot/
(`collect(names, folder)` writes any that are missing first) and saved.
Single-task uses one training task drawn with the seed (paper Sec. IV-B).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from robot_stack.learning import ErrorModel, TaskData, fit_multitask, fit_offset, fit_singletask
from robot_stack.learning.model_cache import trained_or_cached
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings
from robot_stack.scenarios.ballbot.trajectories import trajectory_names

KINDS = ("offset", "singletask", "multitask")


def model_path(out_dir: Path, kind: str, seed: int) -> Path:
    """<out_dir>/models/ballbot_<kind>_seed<training seed>.json: one cached model per training seed."""
    return Path(out_dir) / "models" / f"ballbot_{kind}_seed{seed}.json"


Collect = Callable[[list[str], Path], object]   # (trajectory names, folder) -> writes <folder>/<name>.npz


def training_tasks(settings: BallbotScenarioSettings, out_dir: Path, collect: Collect,
                   progress=None) -> list[TaskData]:
    """The training TaskData (`collect` writes the missing files under the nominal MPC first)."""
    names = trajectory_names(settings.trajectories)[0]
    folder = Path(out_dir) / "tasks" / "ballbot"
    missing = [n for n in names if not (folder / f"{n}.npz").is_file()]
    if missing:
        if progress:
            progress(f"collecting ballbot training data for {missing}")
        collect(missing, folder)
    return [TaskData.load(folder / f"{n}.npz") for n in names]


def _strided(task: TaskData, stride: int) -> TaskData:
    """Every `stride`-th sample of a task (cheaper training on densely sampled closed loops)."""
    if stride == 1:
        return task
    return TaskData(z=task.z[::stride], y=task.y[::stride], name=task.name, t=task.t[::stride],
                    input_names=task.input_names, output_names=task.output_names)


def trained_model(settings: BallbotScenarioSettings, kind: str, out_dir: Path, collect: Collect,
                  progress=None) -> ErrorModel:
    """The cached model of `kind` if it was trained on the current task files and [learning]
    settings (robot_stack.learning.model_cache), else trained with the training seed ([learning]
    seed: the same model for every noise seed of a sweep) and cached (ValueError for an unknown
    kind). A cached model whose task files were deleted is used as it is."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)}, got {kind!r}")
    seed = settings.learning.seed
    path = model_path(out_dir, kind, seed)
    folder = Path(out_dir) / "tasks" / "ballbot"
    if path.is_file() and not all((folder / f"{n}.npz").is_file() for n in trajectory_names(settings.trajectories)[0]):
        return ErrorModel.load(path)  # nothing to check it against
    lrn = settings.learning
    stride = lrn.train_stride
    full = training_tasks(settings, out_dir, collect, progress)
    tasks = [_strided(t, stride) for t in full]
    n_freq = lrn.n_frequencies
    options = dict(lrn.multitask)   # (the values as the file has them: part of the cache key)

    def train() -> ErrorModel:
        if kind == "offset":
            model = fit_offset(tasks, seed=seed, progress=progress)
        elif kind == "multitask":
            model = fit_multitask(tasks, n_frequencies=n_freq, seed=seed, progress=progress, **options)
        else:
            pick = int(np.random.default_rng(seed).integers(len(tasks)))
            if progress:
                progress(f"single-task model on training task {tasks[pick].name!r}")
            model = fit_singletask(tasks[pick], n_frequencies=n_freq, seed=seed, progress=progress)
        used = [t for t in full if t.name in model.task_names]
        for name in ("y", "z"):
            values = np.vstack([getattr(t, name) for t in used])
            model.info[f"{name}_range"] = {"min": values.min(axis=0).tolist(), "max": values.max(axis=0).tolist()}
        return model

    settings = {"method": kind, "seed": seed, "stride": stride, "n_frequencies": n_freq,
                **({"multitask": options} if kind == "multitask" else {})}
    return trained_or_cached(path, full, settings, train, progress or (lambda m: None))


def data_range(model: ErrorModel, out_dir: Path, name: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """(min, max) per entry of the errors y (name "y") or inputs z ("z") of the tasks `model` was trained on.

    From the model's info (written by `trained_model`), else from the task files of its
    `task_names` in out_dir/tasks/ballbot/ (FileNotFoundError naming the missing ones).
    """
    if name not in ("y", "z"):
        raise ValueError(f"name must be 'y' or 'z', got {name!r}")
    stored = model.info.get(f"{name}_range")
    if stored is not None:
        return np.asarray(stored["min"], dtype=float), np.asarray(stored["max"], dtype=float)
    folder = Path(out_dir) / "tasks" / "ballbot"
    missing = [n for n in model.task_names if not (folder / f"{n}.npz").is_file()]
    if missing or not model.task_names:
        raise FileNotFoundError(f"no {name} range in the {model.method} model and no task files {missing} in "
                                f"{folder}: retrain it (delete its file under out/models/)")
    values = np.vstack([getattr(TaskData.load(folder / f"{n}.npz"), name) for n in model.task_names])
    return values.min(axis=0), values.max(axis=0)


def y_range(model: ErrorModel, out_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """`data_range` of the errors y."""
    return data_range(model, out_dir, "y")
