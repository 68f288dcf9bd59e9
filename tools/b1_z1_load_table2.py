"""The paper's Table II protocol on scenario b1_z1_load (lockstep, MuJoCo).

For each task (1: load_constant, 2: load_sin_w2, 3: load_sin_w6, 4 (unseen): load_sin_w4)
and each noise seed (the plant's sensor-noise realisation), run every controller and the
ground-truth MPC; print the median over seeds of the closed-loop cost regret
J(controller) - J(ground_truth) (paper Eq. 11 summed over the run), and write all runs
as JSON. Learned models are trained on demand (cached under out/models/b1_z1_load).

    /work/venv/bin/python tools/b1_z1_load_table2.py --seeds 10 --duration 6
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

from robot_stack.scenarios.b1_z1_load import collect_tasks, summarise  # noqa: E402
from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop, scenario_config  # noqa: E402
from robot_stack.scenarios.b1_z1_load.controllers import controller_model  # noqa: E402

TASKS = {"1": "load_constant", "2": "load_sin_w2", "3": "load_sin_w6", "4": "load_sin_w4"}
CONTROLLERS = ("nominal", "offset", "singletask", "multitask", "nn")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="noise realisations per task (default 10)")
    ap.add_argument("--duration", type=float, default=None, help="s per run (default: the scenario config's)")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default="out/b1_z1_load_table2.json")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")
    cfg = scenario_config(args.set)
    duration = args.duration or cfg.positive("duration_s")
    root = Path.cwd()
    say = lambda s: print(s, flush=True)  # noqa: E731
    collect = lambda names: collect_tasks(cfg, names, root / cfg.string("tasks_dir"), 0, say)  # noqa: E731
    runs = []
    t0 = time.perf_counter()
    for key in args.tasks:
        task = TASKS[key]
        models = {c: controller_model(c, cfg, task, root, collect, say) for c in ("ground_truth", *args.controllers)}
        for seed in range(args.seeds):
            for c, (model, k0, adapt) in models.items():
                s = summarise(cfg, run_loop(cfg, task, model, k0, adapt, duration, seed=seed))
                runs.append({"task": key, "task_name": task, "seed": seed, "controller": c, **s})
                say(f"[{time.perf_counter() - t0:6.0f} s] task {key} seed {seed} {c:12s} "
                    f"J = {s['closed_loop_cost']:.4f} fell = {s['fell']}")
    table = {}
    for key in args.tasks:
        gt = {r["seed"]: r["closed_loop_cost"] for r in runs if r["task"] == key and r["controller"] == "ground_truth"}
        for c in args.controllers:
            regrets = [r["closed_loop_cost"] - gt[r["seed"]] for r in runs if r["task"] == key and r["controller"] == c]
            table.setdefault(c, {})[key] = float(np.median(regrets))
    fell = sum(r["fell"] for r in runs)
    print(f"\nMedian closed-loop cost regret vs ground truth ({args.seeds} seeds, {duration:.1f} s runs; "
          f"runs that fell: {fell} of {len(runs)})")
    print("| controller | " + " | ".join(f"Task {k}" for k in args.tasks) + " |")
    print("|---|" + "---|" * len(args.tasks))
    for c in args.controllers:
        print(f"| {c} | " + " | ".join(f"{table[c][k]:.4f}" for k in args.tasks) + " |")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump({"seeds": args.seeds, "duration_s": duration, "median_regret": table, "runs": runs}, f, indent=1)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
