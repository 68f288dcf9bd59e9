"""`robot-stack run SCENARIO --controller NAME ...`: one closed-loop run of a robot scenario."""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name (see robot_stack/scenarios)")
    parser.add_argument("--controller", required=True, help="nominal, ground_truth, offset, singletask, multitask, nn")
    parser.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    parser.add_argument("--duration", type=float, default=None, metavar="S")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--task", default=None)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config value")
    parser.add_argument("--record", default=None, metavar="PATH", help="write a Rerun recording (.rrd)")
    parser.add_argument("--plots", default=None, metavar="DIR", help="folder for the PNG plots")
    parser.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from robot_stack.config import ConfigError
    from robot_stack.scenarios import RunOptions, scenario

    try:
        summary = scenario(args.scenario).run(RunOptions(controller=args.controller, mode=args.mode, duration_s=args.duration,
                                        seed=args.seed, task=args.task, overrides=list(args.set),
                                        record=args.record, plots=args.plots, save_plots=not args.no_plots,
                                        quiet=args.json)).summary
    except (ConfigError, ValueError) as exc:
        print(f"robot-stack run: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        for key, value in summary.items():
            print(f"{key:<28} {value}")
    return 0 if not summary.get("fell", False) else 1
