"""`robot-stack experiment list | NAME`: run one of the paper's protocols and write its results.

    robot-stack experiment list
    robot-stack experiment NAME [--seeds N] [--first-seed K] [--duration S] [--out DIR]
                                [--set KEY=VALUE ...] [--controllers C ...] [--tasks T ...]
                                [--workers W] [--executor local|ray] [--address ADDR] [--json]

Runs the experiment's sweep in lockstep, appending one record a run to <out>/records.jsonl
(runs already there are skipped, so an interrupted sweep resumes and a rerun executes none),
then writes <out>/<NAME>.md (the table of every record in the folder, the command line, the
date, the machine and the commit) and any figures. Default --out: docs/results/<NAME>/.

A record is keyed by experiment, controller, task, seed (and the experiment's own fields) within
a folder whose records share one resolved scenario config (its hash, `config_hash`, is in every
record's settings: a folder of another config is refused); each record also carries the model's
training key (`model_key`) and the code's commit. With --workers W > 1 (or --executor ray) the
first run of each controller runs here first, so that a model trained on first use is trained
once, then the rest in parallel; the records file is rewritten in the sweep's order at the end.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Callable

from robot_stack.experiments.protocol import RunKey

DEFAULT_OUT = Path("docs") / "results"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", metavar="list|NAME", help="'list', or the experiment to run")
    parser.add_argument("--seeds", type=int, default=None, metavar="N",
                        help="noise seeds per task (default: the experiment's)")
    parser.add_argument("--first-seed", type=int, default=0, metavar="K", help="seeds K .. K + N - 1 (default 0)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="s per run (default: the experiment's, else the scenario config's)")
    parser.add_argument("--out", default=None, metavar="DIR", help="results folder (default docs/results/NAME/)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="scenario config override for every run")
    parser.add_argument("--controllers", nargs="+", default=None, metavar="C",
                        help="only these of the experiment's controllers (its reference runs stay)")
    parser.add_argument("--tasks", nargs="+", default=None, metavar="T", help="only these of the experiment's tasks")
    parser.add_argument("--workers", type=int, default=1, metavar="W",
                        help="runs at once (default 1: one after the other)")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="local processes (default) or Ray tasks")
    parser.add_argument("--address", default=None, metavar="ADDR",
                        help="with --executor ray: an existing cluster (default: a local instance on 127.0.0.1)")
    parser.add_argument("--json", action="store_true", help="print the records and the table as JSON")


def _error(message: str) -> int:
    print(f"robot-stack experiment: {message}", file=sys.stderr)
    return 2


def _list(as_json: bool) -> int:
    from robot_stack.experiments import EXPERIMENTS, experiment

    rows = []
    for name in EXPERIMENTS:
        mod = experiment(name)
        rows.append({"name": name, "summary": (mod.__doc__ or "").strip().splitlines()[0],
                     "default_seeds": mod.DEFAULT_SEEDS})
    if as_json:
        print(json.dumps(rows, indent=1))
    else:
        width = max(len(r["name"]) for r in rows)
        for r in rows:
            print(f"{r['name']:<{width}}  {r['summary']}")
    return 0


def command_line(args: argparse.Namespace, options) -> str:
    """The command that reproduces this sweep, every option spelled out."""
    parts = ["robot-stack", "experiment", args.name, "--seeds", str(options.seeds), "--first-seed",
             str(options.first_seed)]
    if options.duration_s is not None:
        parts += ["--duration", f"{options.duration_s:g}"]
    for item in options.overrides:
        parts += ["--set", item]
    if options.controllers is not None:
        parts += ["--controllers", *options.controllers]
    if options.tasks is not None:
        parts += ["--tasks", *options.tasks]
    parts += ["--out", str(args.out or options.out)]
    return shlex.join(parts) + (" --json" if args.json else "")


def _progress(i: int, n: int, key, wall_s: float, elapsed_s: float) -> str:
    eta = elapsed_s / i * (n - i)
    return (f"run {i}/{n} {key.id}: {wall_s:.1f} s "
            f"(elapsed {elapsed_s / 60:.1f} min, ETA {eta / 60:.1f} min)")


def pilots_first(keys: list, parallel_safe: bool, parallel: bool,
                 model_of: Callable[[RunKey], object] | None = None) -> tuple[list, list]:
    """(keys to run here first, keys for the executor): with a parallel executor, the first key of
    each model (`model_of(key)`, by default its controller) runs first (a model trained on first
    use is then trained once); an experiment that is not parallel-safe runs every key here."""
    if not parallel:
        return [], keys
    if not parallel_safe:
        return keys, []
    model_of = model_of or (lambda k: k.controller)
    seen, first = set(), []
    for k in keys:
        if model_of(k) not in seen:
            seen.add(model_of(k))
            first.append(k)
    return first, [k for k in keys if k not in first]


def run(args: argparse.Namespace) -> int:
    from functools import partial

    from tqdm import tqdm

    from robot_stack.config import ConfigError
    from robot_stack.experiments import EXPERIMENTS, experiment
    from robot_stack.experiments import records as rec
    from robot_stack.experiments.executor import execute, run_sequential
    from robot_stack.experiments.protocol import ExperimentOptions
    from robot_stack.scenarios import scenario

    if args.name == "list":
        return _list(args.json)
    if args.name not in EXPERIMENTS:
        return _error(f"unknown experiment {args.name!r}; known experiments: list, {', '.join(EXPERIMENTS)}")
    mod = experiment(args.name)
    seeds = mod.DEFAULT_SEEDS if args.seeds is None else args.seeds
    if seeds < 1 or args.first_seed < 0:
        return _error("--seeds must be >= 1 and --first-seed >= 0")
    duration = mod.DEFAULT_DURATION_S if args.duration is None else args.duration
    if duration is not None and not duration > 0:
        return _error("--duration must be > 0")
    if args.workers < 1:
        return _error("--workers must be >= 1")
    out = Path(args.out) if args.out else DEFAULT_OUT / args.name
    try:
        resolved = scenario(mod.SCENARIO).config(tuple(args.set)).to_dict()
    except (ConfigError, ValueError) as exc:
        return _error(f"{args.name}: {exc}")
    options = ExperimentOptions(seeds=seeds, first_seed=args.first_seed, duration_s=duration,
                                overrides=tuple(args.set),
                                controllers=None if args.controllers is None else tuple(args.controllers),
                                tasks=None if args.tasks is None else tuple(args.tasks), out=out,
                                config_hash=rec.config_hash(resolved))
    try:
        keys = mod.runs(options)
    except ValueError as exc:   # ConfigError included
        return _error(f"{args.name}: {exc}")
    existing = [r for r in rec.read_records(out) if r.get("experiment") == mod.NAME]
    other = rec.other_settings(existing, options.settings())
    if other:
        return _error(f"{out / rec.RECORDS_FILE} holds runs made with other settings {other} "
                      f"(these: {options.settings()}); choose another --out or remove that file")
    todo = rec.pending(keys, existing)
    log = sys.stderr
    parallel = args.workers > 1 or args.executor == "ray"
    here, rest = pilots_first(todo, getattr(mod, "PARALLEL_SAFE", True), parallel, getattr(mod, "model_of", None))
    print(f"{args.name}: {len(keys)} runs, {len(keys) - len(todo)} already in {out / rec.RECORDS_FILE}, "
          f"{len(todo)} to run" + (f" ({len(here)} here first, {len(rest)} on {args.workers} workers "
                                   f"via {args.executor})" if parallel else ""), file=log, flush=True)
    if parallel and not getattr(mod, "PARALLEL_SAFE", True):
        print(f"{args.name}: its runs share files a parallel run would race on; running them one by one",
              file=log, flush=True)
    started = time.perf_counter()
    finished = 0
    commit = rec.repository_commit()
    bar = tqdm(total=len(todo), desc=args.name, unit="run", file=log, disable=not todo, dynamic_ncols=True)

    def done(key, record: dict) -> None:
        nonlocal finished
        record["settings"] = options.settings()
        record["commit"] = commit
        rec.append_record(out, record)
        existing.append(record)
        finished += 1
        bar.update(1)
        bar.write(_progress(finished, len(todo), key, record.get("wall_s", 0.0), time.perf_counter() - started),
                  file=log)

    work = partial(mod.run_one, options=options)
    try:
        run_sequential(here, work, done)
        execute(args.executor, rest, work, done, args.workers, args.address)
    except Exception as exc:
        print(f"{args.name}: a run failed ({exc!r}); the {finished} runs finished before it are in "
              f"{out / rec.RECORDS_FILE}, and the same command resumes from there", file=log, flush=True)
        raise
    finally:
        bar.close()
    if not rec.pending(keys, existing):
        rec.rewrite_in_order(out, keys)
        existing = [r for r in rec.read_records(out) if r.get("experiment") == mod.NAME]
    table = mod.table(existing)
    figures = list(mod.figures(existing, options)) if hasattr(mod, "figures") else []
    summary = (mod.__doc__ or "").strip()
    report = rec.write_report(out / f"{args.name}.md", args.name, summary, table, command_line(args, options),
                              len(existing), figures)
    if args.json:
        print(json.dumps({"experiment": args.name, "executed": finished, "report": str(report),
                          "figures": [str(f) for f in figures], "table": table, "records": existing}, indent=1))
    else:
        print(table)
        print(f"\nwrote {report}" + "".join(f"\nwrote {f}" for f in figures))
    return 0
