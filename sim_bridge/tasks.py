"""Tasks: a scene, its parameter changes, disturbances, sensor noise and a seed (configs/tasks/).

A task file holds

    scene = "b1_z1_load"            # a scene of sim_bridge.scenes
    seed = 0                        # seeds noise and random disturbances
    extends = "other_task"          # optional: deep-merged over that task file
    [scene_overrides.<table>]       # merged over the scene config (door friction, perturbation ...)
    [[disturbances]]                # zero or more, see sim_bridge.disturbances
    [noise]                         # std per sensor channel, see sim_bridge.sensor_noise
    [plant]
    rate_hz = 1000.0                # physics rate (timestep = 1 / rate_hz)

`load_task(name, **overrides)` deep-merges keyword overrides over the file like
`scenes.build` does (`load_task("load_sin", disturbances=[...], seed=3)`); `load_task_file(path)`
reads a task file outside configs/tasks/ (its `extends` names a file beside it). A key the
task format does not have is a ConfigError when the task is loaded; the values are checked
where they are used (the plant reads every table when it is built).
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robot_stack.config import Config, ConfigError, check_keys, repo_configs_dir
from sim_bridge import scenes
from sim_bridge.scenes import _deep_merge, merge_overrides


TASK_KEYS = ("scene", "seed", "extends", "scene_overrides", "disturbances", "noise", "plant")
PLANT_KEYS = ("rate_hz",)


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    return "a table" if isinstance(value, dict) else type(value).__name__


def _check_overrides(over: Config, scene: dict, scene_name: str, top: bool = True) -> None:
    """Each key of `over` (a task's scene overrides) one of the scene's (or, at the top, an
    optional table of scenes.merge_overrides), each value of the kind of the scene's value it
    replaces (a number for a number, a list of as many entries of the same kinds ...): the
    scene builder would name the scene file, this names the task's key."""
    for key in over.keys():
        where = f"{over.source}: key '{over._key(key)}'"
        if key not in scene:
            if top and key in scenes._OPTIONAL_TABLES:
                continue   # checked where it is used
            name = over._key(key).split(".", 1)[1]
            raise ConfigError(f"{where}: override '{name}' names no key of scene {scene_name!r} "
                              f"(keys here: {sorted(scene)})")
        value, ref = over.get(key), scene[key]
        if isinstance(ref, dict) and isinstance(value, dict):
            _check_overrides(over.table(key), ref, scene_name, top=False)
            continue
        same = _kind(value) == _kind(ref)
        if same and isinstance(ref, list):
            same = len(value) == len(ref) and all(_kind(v) == _kind(r) for v, r in zip(value, ref))
        if not same:
            shape = f" of {len(ref)} entries" if isinstance(ref, list) else ""
            raise ConfigError(f"{where} must be {_kind(ref)}{shape} like the scene's value {ref!r}, got {value!r}")


def task_names() -> list[str]:
    """Every task file in configs/tasks/ (by stem)."""
    return sorted(p.stem for p in (repo_configs_dir() / "tasks").glob("*.toml"))


@dataclass(frozen=True)
class Task:
    """A resolved task config."""

    name: str
    config: Config

    @property
    def scene(self) -> str:
        return self.config.string("scene", choices=scenes.SCENE_NAMES)

    @property
    def seed(self) -> int:
        return self.config.integer("seed", min=0)

    def scene_config(self) -> Config:
        """The scene config with this task's overrides and plant rate."""
        over = self.config.table("scene_overrides", {})
        plant = self.config.table("plant")
        check_keys(plant, PLANT_KEYS)
        rate = plant.positive("rate_hz")
        _check_overrides(over, scenes.scene_config(self.scene).to_dict(), self.scene)
        overrides = _deep_merge(over.to_dict(), {"physics": {"timestep": 1.0 / rate}})
        return scenes.scene_config(self.scene, **overrides)

    def fingerprint(self) -> str:
        """A hash (hex) of everything the task's physics is made of: the resolved task table
        and its scene config. Collected task data carries it, so data of a task whose config
        changed since is recollected (robot_stack.scenarios.b1_z1_load.controllers.trained_model)."""
        blob = json.dumps({"task": self.config.to_dict(), "scene": self.scene_config().to_dict()},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def disturbance_tables(self) -> list[Config]:
        items = self.config.get("disturbances", [])
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise ConfigError(f"{self.config.source}: key 'disturbances' must be an array of tables")
        return [Config(i, self.config.source, f"disturbances[{k}]") for k, i in enumerate(items)]

    def noise_table(self) -> Config:
        return self.config.table("noise")

    def robot_perturbation(self) -> Config | None:
        """The ballbot perturbation applied to the plant (for a ground-truth controller's model)."""
        over = self.config.table("scene_overrides", {})
        return over.table("perturbation") if "perturbation" in over else None

    def rngs(self) -> tuple[np.random.Generator, np.random.Generator]:
        """Independent generators (noise, disturbances) from the seed."""
        a, b = np.random.SeedSequence(self.seed).spawn(2)
        return np.random.default_rng(a), np.random.default_rng(b)


def _task_path(name: str) -> Path:
    path = repo_configs_dir() / "tasks" / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"unknown task {name!r}; expected one of {task_names()}")
    return path


def load_task(name: str, **overrides: Any) -> Task:
    """Task `name` (a file stem of configs/tasks/), with `extends` resolved and overrides merged."""
    return _load(_task_path(name), name, overrides)


def load_task_file(path: str | Path, **overrides: Any) -> Task:
    """The task in the file at `path` (named after its stem), as `load_task` reads one of configs/tasks/."""
    path = Path(path)
    return _load(path, path.stem, overrides)


def _load(path: Path, name: str, overrides: dict[str, Any]) -> Task:
    data = Config.load(path).to_dict()
    chain = [name]
    while "extends" in data:
        parent = data.pop("extends")
        if not isinstance(parent, str) or parent in chain:
            raise ConfigError(f"{path}: key 'extends' must name another task, got {parent!r}")
        parent_path = path.parent / f"{parent}.toml"
        if "/" in parent or not parent_path.is_file():
            known = sorted(p.stem for p in path.parent.glob("*.toml"))
            raise ConfigError(f"{path}: key 'extends' names no task file: {parent!r}; expected one of {known}")
        chain.append(parent)
        data = _deep_merge(Config.load(parent_path).to_dict(), data)
    check_keys(Config(data, str(path)), TASK_KEYS)
    # `disturbances` (an array) is replaced whole; `scene_overrides` is checked by the scene.
    replaced = {k: overrides.pop(k) for k in ("disturbances", "scene_overrides") if k in overrides}
    data = merge_overrides(data, overrides, str(path))
    if "disturbances" in replaced:
        data["disturbances"] = copy.deepcopy(replaced["disturbances"])
    if "scene_overrides" in replaced:
        extra = replaced["scene_overrides"]
        extra = extra.to_dict() if isinstance(extra, Config) else extra
        if not isinstance(data.get("scene_overrides", {}), dict):
            raise ConfigError(f"{path}: key 'scene_overrides' must be a table")
        data["scene_overrides"] = _deep_merge(data.get("scene_overrides", {}), extra)
    task = Task(name, Config(data, source=str(path) + (" (+ overrides)" if overrides else "")))
    task.scene  # validate early: unknown scene names fail here
    task.seed
    check_keys(task.config.table("plant"), PLANT_KEYS)
    return task
