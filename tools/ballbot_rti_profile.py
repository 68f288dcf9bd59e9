"""Where the ballbot MPC's RTI step spends its time, in the lockstep loop (one process).

    python tools/ballbot_rti_profile.py --controller multitask [--set 'solver.codegen.flags=["-O2"]' ...]

Runs `robot-stack run ballbot` in this process and prints, over the MPC ticks after the first,
the median / p99 of the whole step, of the preparation (linearisation, generated code) and of
the feedback (the QP), and the QP iteration counts: the timings every `Plan` carries, as the
run's log records them per MPC tick (`rti_ms`; `preparation_ms`, `feedback_ms`,
`qp_iterations` where the log has them). Same machine caveats as every benchmark: run it alone.
Needs the package installed (`pip install -e .`).
"""

from __future__ import annotations

import argparse

import numpy as np

from robot_stack.machine import machine_line
from robot_stack.scenarios import RunOptions, scenario

# run-log key -> (label, unit)
FIELDS = {"rti_ms": ("step", "ms"), "preparation_ms": ("preparation", "ms"), "feedback_ms": ("feedback (QP)", "ms"),
          "qp_iterations": ("QP iterations", "")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="multitask")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=None, metavar="S")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    log = scenario("ballbot").run(RunOptions(controller=args.controller, seed=args.seed, duration_s=args.duration,
                                             overrides=args.overrides, quiet=True)).log
    n = len(log["rti_ms"]) - 1
    print(f"ballbot {args.controller}, seed {args.seed}, overrides {args.overrides}: {n} MPC ticks after the first")
    for key, (label, unit) in FIELDS.items():
        if key not in log:
            print(f"  {label:<14} not in the run log")
            continue
        v = np.asarray(log[key], dtype=float)[1:]
        print(f"  {label:<14} median {np.median(v):6.2f} {unit:<2}  p99 {np.percentile(v, 99):6.2f} {unit:<2}"
              f"  max {v.max():6.2f} {unit}")
    print(f"  {machine_line()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
