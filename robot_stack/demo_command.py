"""`robot-stack demo`: the default demo.

Until the runtime's process set is wired in, the demo is the learning pipeline
on the paper's first regression problem: train the offset, single-task and
multi-task models on Tasks 1-3, adapt each online on the unseen Task 4, and
print the table.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    from robot_stack.learning import fit_multitask, fit_offset, fit_singletask
    from robot_stack.learning import paper_problems as pp
    from robot_stack.learning.evaluation import adapted_scores

    opts = pp.TrajectoryOptions()
    domain = (0.35, 0.65)
    train, _ = pp.sinusoid_tasks(domain, args.seed, opts)
    stream, truth = pp.sinusoid_tasks(domain, args.seed + 101, opts, names=("task4",))
    test, _ = pp.sinusoid_tasks(domain, args.seed + 202, opts, names=("task4",))
    print("demo: learn the load's vertical error from Tasks 1-3 (e = -1.6, 3 sin(2 pi 2 z), 3 sin(2 pi 6 z)),")
    print("      adapt online on unseen Task 4 (3 sin(2 pi 4 z)) over 0.3 m of load height")
    methods = [("offset", lambda: fit_offset(train, seed=args.seed))]
    methods += [(f"single-task ({t.name})", lambda t=t: fit_singletask(t, 3, seed=args.seed)) for t in train]
    methods += [("multi-task (6)", lambda: fit_multitask(train, 3, seed=args.seed,
                                                         progress=lambda s: print(f"  {s}", flush=True)))]
    rows = []
    for label, fit in methods:
        print(f"training {label} ...", flush=True)
        s = adapted_scores(fit(), stream[0], test[0], truth["task4"], 1e-6, opts.noise_std**2)
        rows.append((label, s["rmse"], s["nll"]))
    print(f"\n{'method':<24}{'Task 4 RMSE':>12}{'Task 4 NLL':>12}")
    for label, r, n in rows:
        print(f"{label:<24}{r:>12.3f}{n:>12.3f}")
    return 0
