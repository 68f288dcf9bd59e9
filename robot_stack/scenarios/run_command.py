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
    parser.add_argument("--gait", default=None, metavar="NAME",
                        help="walk with configs/gaits/NAME.toml (B1 + Z1 scenarios; = --set walking.gait=NAME)")
    parser.add_argument("--base-velocity", default=None, metavar="VX,VY,WZ",
                        help="walking command: m/s forward, m/s left, rad/s (= --set walking.base_velocity=[VX,VY,WZ]); "
                             "write a negative first value as --base-velocity=-0.3,0,0")
    parser.add_argument("--record", default=None, metavar="PATH", help="write a Rerun recording (.rrd)")
    parser.add_argument("--plots", default=None, metavar="DIR", help="folder for the PNG plots")
    parser.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def walking_overrides(gait: str | None, base_velocity: str | None) -> list[str]:
    """The --set overrides of --gait NAME and --base-velocity VX,VY,WZ (ValueError on a malformed command)."""
    out = [] if gait is None else [f"walking.gait={json.dumps(gait)}"]
    if base_velocity is not None:
        parts = base_velocity.split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != 3:
            raise ValueError(f"--base-velocity takes VX,VY,WZ (three numbers: m/s, m/s, rad/s), got {base_velocity!r}")
        out.append(f"walking.base_velocity={json.dumps(values)}")
    return out


def run(args: argparse.Namespace) -> int:
    from robot_stack.config import ConfigError
    from robot_stack.scenarios import RunOptions, scenario

    try:
        overrides = walking_overrides(args.gait, args.base_velocity) + list(args.set)
        summary = scenario(args.scenario).run(RunOptions(controller=args.controller, mode=args.mode, duration_s=args.duration,
                                        seed=args.seed, task=args.task, overrides=overrides,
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
