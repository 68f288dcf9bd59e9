"""The paper's Table II protocol on scenario b1_z1_load (lockstep, MuJoCo).

For each task (1: load_constant, 2: load_sin_w2, 3: load_sin_w6, 4 (unseen): load_sin_w4)
and each noise seed (the plant's sensor-noise realisation), run every controller and the
ground-truth MPC; print the median over seeds of the closed-loop cost regret
J(controller) - J(ground_truth) (paper Eq. 11 summed over the run), and write all runs
as JSON. Learned models are trained on demand (cached under out/models/b1_z1_load).

    /work/venv/bin/python tools/b1_z1_load_table2.py --seeds 10 --duration 6

On a shared machine the tasks can run as separate processes (`--tasks 2 --out a.json`, ...)
and be merged: `--merge a.json b.json ... --out all.json` prints the table of all their runs.
"""

from __future__ import annotations

import argparse
import json
import os
import re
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
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="print (and write to --out) the table of these runs")
    args = ap.parse_args()
    if args.merge:
        runs, duration = [], args.duration
        for path in args.merge:
            if path.endswith(".log"):      # the progress lines of an interrupted run
                runs += runs_from_log(path)
                continue
            with open(path, encoding="utf-8") as f:
                d = json.load(f)
            runs += d["runs"]
            duration = d["duration_s"]
        keys = sorted({r["task"] for r in runs})
        controllers = [c for c in CONTROLLERS if any(r["controller"] == c for r in runs)]
        n_seeds = len({r["seed"] for r in runs})
        return report(runs, keys, controllers, n_seeds, duration, args.out)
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
    return report(runs, args.tasks, args.controllers, args.seeds, duration, args.out)


LOG_LINE = re.compile(r"task (\S+) seed (\d+) (\S+)\s+J = (\S+) fell = (True|False)")


def runs_from_log(path: str) -> list[dict]:
    """Run records (task, seed, controller, closed_loop_cost, fell) from a progress log; only
    (task, seed) pairs for which every controller in the log finished are kept."""
    runs = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            m = LOG_LINE.search(line)
            if m:
                runs.append({"task": m[1], "seed": int(m[2]), "controller": m[3],
                             "closed_loop_cost": float(m[4]), "fell": m[5] == "True"})
    names = {r["controller"] for r in runs}
    done = {(r["task"], r["seed"]) for r in runs
            if {q["controller"] for q in runs if q["task"] == r["task"] and q["seed"] == r["seed"]} == names}
    return [r for r in runs if (r["task"], r["seed"]) in done]


def report(runs: list[dict], task_keys: list[str], controllers: list[str], seeds: int, duration: float,
           out: str) -> int:
    """Print the median-regret table of `runs` and write them with it to `out` (JSON)."""
    table = {}
    for key in task_keys:
        gt = {r["seed"]: r["closed_loop_cost"] for r in runs if r["task"] == key and r["controller"] == "ground_truth"}
        for c in controllers:
            regrets = [r["closed_loop_cost"] - gt[r["seed"]] for r in runs if r["task"] == key and r["controller"] == c]
            table.setdefault(c, {})[key] = float(np.median(regrets))
    fell = sum(r["fell"] for r in runs)
    print(f"\nMedian closed-loop cost regret vs ground truth ({seeds} seeds, {duration:.1f} s runs; "
          f"runs that fell: {fell} of {len(runs)})")
    print("| controller | " + " | ".join(f"Task {k}" for k in task_keys) + " |")
    print("|---|" + "---|" * len(task_keys))
    for c in controllers:
        print(f"| {c} | " + " | ".join(f"{table[c][k]:.4f}" for k in task_keys) + " |")
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    with open(out, "w", encoding="utf-8") as f:
        json.dump({"seeds": seeds, "duration_s": duration, "median_regret": table, "runs": runs}, f, indent=1)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
