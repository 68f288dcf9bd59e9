"""`robot-stack train CONFIG`: fit an error model from task-data files and write the artifact.

The config is TOML:

    [data]
    files = ["tasks/*.npz"]       # task-data files (globs), relative to the config file
    [model]
    method = "multitask"          # multitask | singletask | offset | nn
    n_frequencies = 3             # multitask, singletask
    seed = 0
    task = "task_2"               # singletask: which task's file to train on (default: the first)
    hidden = [50, 50]             # nn
    n_features = 9                # nn
    [model.options]               # keyword options of the fit function (see its docstring)
    n_restarts = 3
    [output]
    path = "model.json"           # relative to the config file
"""

from __future__ import annotations

import argparse
import glob
import sys
import time
from pathlib import Path

METHODS = ("multitask", "singletask", "offset", "nn")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="training config (TOML)")
    parser.add_argument("--output", help="override [output].path")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set model.seed=3")


def task_files(patterns: list[str], base: Path) -> list[Path]:
    """Expand the data patterns (relative to base); an error naming any pattern that matches nothing."""
    files: list[Path] = []
    for pat in patterns:
        full = pat if Path(pat).is_absolute() else str(base / pat)
        hits = sorted(glob.glob(full))
        if not hits:
            raise ValueError(f"data.files: {pat!r} matches no file (looked in {base})")
        files.extend(Path(h) for h in hits)
    return files


def run(args: argparse.Namespace) -> int:
    from robot_stack.config import Config, ConfigError
    from robot_stack.learning import TaskData, fit_multitask, fit_nn, fit_offset, fit_singletask
    from robot_stack.learning.evaluation import task_nll

    try:
        cfg = Config.load(args.config).with_overrides(args.set)
        base = Path(args.config).resolve().parent
        model_cfg = cfg.table("model")
        method = model_cfg.string("method", choices=METHODS)
        seed = model_cfg.integer("seed", 0)
        options = model_cfg.table("options", {}).to_dict()
        files = task_files(cfg.table("data").get("files", type=list), base)
        out = Path(args.output) if args.output else (base / cfg.table("output").string("path")).resolve()
        tasks = [TaskData.load(f) for f in files]
    except (ConfigError, ValueError) as exc:
        print(f"robot-stack train: {exc}", file=sys.stderr)
        return 2
    print(f"train: {method} on {len(tasks)} task(s): " +
          ", ".join(f"{t.name} ({t.n_samples} samples)" for t in tasks))

    def progress(line: str) -> None:
        print(f"  {line}", flush=True)

    t0 = time.perf_counter()
    try:
        if method == "multitask":
            model = fit_multitask(tasks, model_cfg.integer("n_frequencies", min=1), seed=seed,
                                  progress=progress, **options)
        elif method == "singletask":
            names = [t.name for t in tasks]
            name = model_cfg.string("task", names[0])
            if name not in names:
                raise ConfigError(f"{cfg.source}: key 'model.task' is {name!r}; the data has tasks {names}")
            model = fit_singletask(tasks[names.index(name)], model_cfg.integer("n_frequencies", min=1),
                                   seed=seed, progress=progress, **options)
        elif method == "offset":
            model = fit_offset(tasks, seed=seed, progress=progress, **options)
        else:
            model = fit_nn(tasks, hidden=tuple(model_cfg.get("hidden", [50, 50], type=list)),
                           n_features=model_cfg.integer("n_features", 9, min=1), seed=seed,
                           progress=progress, **options)
    except (ConfigError, ValueError, TypeError) as exc:
        print(f"robot-stack train: {exc}", file=sys.stderr)
        return 2
    print(f"trained in {time.perf_counter() - t0:.2f} s")
    print(f"{'task':<24}{'component':<16}{'train NLL':>12}{'val NLL':>12}")
    for t in tasks:
        for name, (tr, va) in zip(model.output_names, task_nll(model, t)):
            print(f"{t.name:<24}{name:<16}{tr:>12.4f}{va:>12.4f}")
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    print(f"wrote {out}")
    return 0
