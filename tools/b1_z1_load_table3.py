"""The paper's Table III protocol (sin + exp disturbance) on scenario b1_z1_load (lockstep, MuJoCo).

Tasks: f = a sin(-2 pi wbar z0) + b exp([z0, z0dot] . k), wbar = -3, k = [1, 1]
(configs/tasks/load_sin_exp.toml); training (a, b) and test (a, b) = (6, -8) in the
scenario config's [sin_exp] table (robot_stack/scenarios/b1_z1_load/sin_exp.py). For each
test task and each noise seed (the plant's sensor-noise realisation) run the ground-truth
MPC, the nominal MPC, multi-task with 6 and 9 features (trained on 5 tasks) and the neural
network with 9 and 20 features (trained on 10 tasks); print the median and the 25 % / 75 %
quantiles over seeds of the closed-loop cost regret J(controller) - J(ground_truth) (paper
Eq. 11 summed over the run), and write all runs as JSON. Training data (nominal MPC) and
models are made on demand and cached (out/tasks|models/b1_z1_load_sin_exp).

    /work/venv/bin/python tools/b1_z1_load_table3.py --seeds 10 --duration 6
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot_stack.scenarios.b1_z1_load import summarise  # noqa: E402
from robot_stack.scenarios.b1_z1_load import sin_exp as se  # noqa: E402
from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop, scenario_config  # noqa: E402

COMPARED = tuple(c for c in se.CONTROLLERS if c != "ground_truth")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="noise realisations per test task (default 10)")
    ap.add_argument("--duration", type=float, default=None, help="s per run (default: the scenario config's)")
    ap.add_argument("--controllers", nargs="+", default=list(COMPARED), choices=COMPARED)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default="out/b1_z1_load_table3.json")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")
    cfg = scenario_config(args.set)
    duration = args.duration or cfg.positive("duration_s")
    root = Path.cwd()
    say = lambda s: print(s, flush=True)  # noqa: E731
    base_task = cfg.table("sin_exp").string("task")
    tests = se.pairs(cfg, "test_ab")
    runs = []
    t0 = time.perf_counter()
    for ab in tests:
        name = se.task_name(ab)
        over = se.task_overrides(cfg, ab)
        models = {c: se.controller_model(c, cfg, ab, root, say) for c in ("ground_truth", *args.controllers)}
        for seed in range(args.seeds):
            for c, (model, k0, adapt) in models.items():
                s = summarise(cfg, run_loop(cfg, base_task, model, k0, adapt, duration, seed=seed, task_overrides=over))
                runs.append({"task": name, "a": ab[0], "b": ab[1], "seed": seed, "controller": c, **s})
                say(f"[{time.perf_counter() - t0:6.0f} s] {name} seed {seed} {c:12s} "
                    f"J = {s['closed_loop_cost']:.4f} fell = {s['fell']}")
    table = {}
    for ab in tests:
        name = se.task_name(ab)
        gt = {r["seed"]: r["closed_loop_cost"] for r in runs if r["task"] == name and r["controller"] == "ground_truth"}
        for c in args.controllers:
            reg = [r["closed_loop_cost"] - gt[r["seed"]] for r in runs if r["task"] == name and r["controller"] == c]
            table.setdefault(c, {})[name] = {"median": float(np.median(reg)), "q25": float(np.percentile(reg, 25)),
                                             "q75": float(np.percentile(reg, 75))}
    fell = sum(r["fell"] for r in runs)
    print(f"\nClosed-loop cost regret vs ground truth ({args.seeds} seeds, {duration:.1f} s runs; "
          f"runs that fell: {fell} of {len(runs)})")
    for ab in tests:
        name = se.task_name(ab)
        print(f"\n{name}\n| controller | median | 75 % quantile | 25 % quantile |\n|---|---|---|---|")
        for c in args.controllers:
            v = table[c][name]
            print(f"| {c} | {v['median']:.4f} | {v['q75']:.4f} | {v['q25']:.4f} |")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump({"seeds": args.seeds, "duration_s": duration, "regret": table, "runs": runs}, f, indent=1)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
