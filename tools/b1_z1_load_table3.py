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

Seeds can be split over processes (`--first-seed 5 --seeds 5 --out b.json`) and merged:
`--merge a.json b.json (or progress logs) --out all.json`.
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
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    ap.add_argument("--merge", nargs="+", metavar="JSON_OR_LOG", help="print (and write to --out) the table of these runs")
    args = ap.parse_args()
    if args.merge:
        runs, duration = [], args.duration
        for path in args.merge:
            if path.endswith(".log"):
                runs += runs_from_log(path)
                continue
            with open(path, encoding="utf-8") as f:
                d = json.load(f)
            runs += d["runs"]
            duration = d["duration_s"]
        controllers = [c for c in COMPARED if any(r["controller"] == c for r in runs)]
        return report(runs, sorted({r["task"] for r in runs}), controllers, duration, args.out)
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
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for c, (model, k0, adapt) in models.items():
                s = summarise(cfg, run_loop(cfg, base_task, model, k0, adapt, duration, seed=seed, task_overrides=over))
                runs.append({"task": name, "a": ab[0], "b": ab[1], "seed": seed, "controller": c, **s})
                say(f"[{time.perf_counter() - t0:6.0f} s] {name} seed {seed} {c:12s} "
                    f"J = {s['closed_loop_cost']:.4f} fell = {s['fell']}")
    return report(runs, [se.task_name(ab) for ab in tests], args.controllers, duration, args.out)


LOG_LINE = re.compile(r"\] (\S+) seed (\d+) (\S+)\s+J = (\S+) fell = (True|False)")


def runs_from_log(path: str) -> list[dict]:
    """Run records from a progress log; only seeds for which every controller finished."""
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


def report(runs: list[dict], tasks: list[str], controllers: list[str], duration: float, out: str) -> int:
    """Print median / quartile regret per test task and write the runs with it to `out` (JSON)."""
    table = {}
    for name in tasks:
        gt = {r["seed"]: r["closed_loop_cost"] for r in runs if r["task"] == name and r["controller"] == "ground_truth"}
        for c in controllers:
            reg = [r["closed_loop_cost"] - gt[r["seed"]] for r in runs if r["task"] == name and r["controller"] == c]
            table.setdefault(c, {})[name] = {"median": float(np.median(reg)), "q25": float(np.percentile(reg, 25)),
                                             "q75": float(np.percentile(reg, 75))}
    fell = sum(r["fell"] for r in runs)
    n_seeds = len({r["seed"] for r in runs})
    print(f"\nClosed-loop cost regret vs ground truth ({n_seeds} seeds, {duration:.1f} s runs; "
          f"runs that fell: {fell} of {len(runs)})")
    for name in tasks:
        print(f"\n{name}\n| controller | median | 75 % quantile | 25 % quantile |\n|---|---|---|---|")
        for c in controllers:
            v = table[c][name]
            print(f"| {c} | {v['median']:.4f} | {v['q75']:.4f} | {v['q25']:.4f} |")
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    with open(out, "w", encoding="utf-8") as f:
        json.dump({"seeds": n_seeds, "duration_s": duration, "regret": table, "runs": runs}, f, indent=1)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
