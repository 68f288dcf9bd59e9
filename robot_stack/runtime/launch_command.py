"""`robot-stack launch CONFIG [--mode M] [--duration S] [--record PATH] [--set KEY=VALUE ...]`."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="launch TOML (e.g. configs/launch/demo.toml)")
    parser.add_argument("--mode", choices=("realtime", "lockstep", "distributed-lockstep"), default=None,
                        help="default: [launch].mode of the config")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="seconds to run (simulated time in lockstep); default: [launch].duration_s")
    parser.add_argument("--record", default=None, metavar="PATH", help="write a Rerun recording (.rrd)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. nodes.mpc.rate_hz=50 (repeatable)")


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from robot_stack.config import ConfigError
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.launcher import launch

    try:
        spec = load_launch_config(args.config, args.set)
        if args.duration is not None and not args.duration > 0:
            raise ConfigError(f"--duration must be > 0, got {args.duration}")
        if args.record and not Path(args.record).resolve().parent.is_dir():
            raise ConfigError(f"--record {args.record}: directory {Path(args.record).resolve().parent} does not exist")
        mode = args.mode or spec.mode
        duration = args.duration if args.duration is not None else spec.duration_s
        result = launch(spec, mode, duration, args.record, announce=lambda s: print(s, flush=True))
    except ConfigError as exc:
        print(f"robot-stack launch: {exc}", file=sys.stderr)
        return 2
    if args.record:
        print(f"recording: {args.record} (robot-stack inspect {args.record})")
    for name in [n.name for n in spec.nodes if n.name in result.counters]:
        c = result.counters[name]
        rejected = sum(v for k, v in c.items() if "/rejected_" in k)
        print(f"  {name:<12} ticks {int(c.get('ticks', 0)):>7}  deadline misses {int(c.get('deadline_misses', 0)):>5}"
              f"  skipped {int(c.get('skipped_ticks', 0)):>5}  rejected messages {int(rejected)}")
    if result.failure:
        print(f"failed: node {result.failure.node}: {result.failure.reason}", file=sys.stderr)
    return result.exit_code


if __name__ == "__main__":  # `python -m robot_stack.runtime.launch_command ...`, same as the CLI verb
    import sys

    _parser = argparse.ArgumentParser(prog="robot-stack launch")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
