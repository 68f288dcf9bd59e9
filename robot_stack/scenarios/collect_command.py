"""`robot-stack collect SCENARIO`: run the scenario's training tasks under the nominal controller
and write one task-data file per task (docs/task-data-format.md)."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario")
    parser.add_argument("--out", default=None, metavar="DIR", help="default out/tasks/<scenario>")
    parser.add_argument("--task", action="append", default=None, help="a task to collect (repeatable)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")


def run(args: argparse.Namespace) -> int:
    from robot_stack.config import ConfigError
    from robot_stack.scenarios import CollectOptions, scenario

    try:
        files = scenario(args.scenario).collect(
            CollectOptions(out_dir=args.out, tasks=args.task, seed=args.seed, overrides=list(args.set)))
    except (ConfigError, ValueError) as exc:
        print(f"robot-stack collect: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f"wrote {f}")
    return 0
