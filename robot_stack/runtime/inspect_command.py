"""`robot-stack inspect RECORDING [--json]`: per-node timing and the verdict against the stored budgets."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="a .rrd written by `robot-stack launch --record`")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")


def run(args: argparse.Namespace) -> int:
    """0 if every budget is met, 1 if one is missed, 2 if the file cannot be read."""
    import json
    import math
    import sys

    from robot_stack.runtime.inspect_recording import format_report, inspect_recording

    try:
        report = inspect_recording(args.recording)
    except (FileNotFoundError, ValueError, OSError) as exc:
        print(f"robot-stack inspect: {exc}", file=sys.stderr)
        return 2
    if args.json:
        import numpy as np

        def clean(o):
            if isinstance(o, np.generic):
                o = o.item()
            if isinstance(o, float) and not math.isfinite(o):
                return None
            if isinstance(o, dict):
                return {k: clean(v) for k, v in o.items()}
            if isinstance(o, list):
                return [clean(v) for v in o]
            return o
        print(json.dumps(clean(report), indent=1))
    else:
        print(format_report(report))
    return 0 if report["budgets_met"] else 1


if __name__ == "__main__":  # `python -m robot_stack.runtime.inspect_command ...`, same as the CLI verb
    import sys

    _parser = argparse.ArgumentParser(prog="robot-stack inspect")
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
