"""Where the ballbot MPC's RTI step spends its time, in the lockstep loop (one process).

    python tools/ballbot_rti_profile.py --controller multitask [--set 'solver.codegen.flags=["-O2"]' ...]

Runs `robot-stack run ballbot` in this process and prints, over the MPC ticks after the
first, the median / p99 of the whole step, of the preparation (linearisation, generated
code) and of the feedback (the QP), and the QP iteration counts. Same machine caveats as
every benchmark: run it alone.
"""

from __future__ import annotations

import argparse

import numpy as np

import robot_stack.mpc.rti_solver as rti_solver
from robot_stack.machine import machine_line
from robot_stack.scenarios import RunOptions
from robot_stack.scenarios.ballbot import scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="multitask")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    steps: list[tuple[int, float, float, float]] = []
    plain_step = rti_solver.RTISolver.step

    def logged_step(self, *a, **k):
        plan = plain_step(self, *a, **k)
        steps.append((plan.qp_iterations, plan.total_ms, plan.preparation_ms, plan.feedback_ms))
        return plan

    rti_solver.RTISolver.step = logged_step
    try:
        scenario.run(RunOptions(controller=args.controller, seed=args.seed, overrides=args.overrides, quiet=True))
    finally:
        rti_solver.RTISolver.step = plain_step
    iters, total, prep, feedback = np.array(steps[1:], dtype=float).T
    print(f"ballbot {args.controller}, seed {args.seed}, overrides {args.overrides}: {iters.size} MPC ticks")
    for name, ms in (("step", total), ("preparation", prep), ("feedback (QP)", feedback)):
        print(f"  {name:<14} median {np.median(ms):6.2f} ms   p99 {np.percentile(ms, 99):6.2f} ms")
    print(f"  QP iterations  median {np.median(iters):.0f}   max {iters.max():.0f}")
    print(f"  {machine_line()}")


if __name__ == "__main__":
    main()
