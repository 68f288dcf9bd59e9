"""The paper's ballbot protocol (Sec. IV-B, Fig. 4, Table IV) on several noise realizations.

For each seed (one sensor-noise realization of the perturbed plant), every controller runs
the unseen test trajectory in lockstep with the controller reading the noisy sensors;
the ground-truth MPC runs first, and every other controller's joint-position RMSE is taken
against it. Writes out/experiments/ballbot/results.json, a boxplot PNG of the joint RMSE
and prints the median final end-effector errors beside the paper's Table IV.

    /work/venv/bin/python tools/ballbot_experiment.py --seeds 10
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot_stack.machine import machine_line  # noqa: E402
from robot_stack.scenarios import RunOptions, scenario_module  # noqa: E402

ORDER = ("ground_truth", "nominal", "offset", "singletask", "multitask")
#: Paper Table IV, median final end-effector error [m] (the paper reports no offset/single-task values here).
PAPER_FINAL_EE = {"ground_truth": 0.0167, "multitask": 0.0182, "nominal": 0.0765}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--controllers", nargs="+", default=list(ORDER), choices=ORDER)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", default="out/experiments/ballbot")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    mod = scenario_module("ballbot")
    overrides = ["closed_loop.state_source=sensors", *args.set]
    # ground truth first (the others' joint RMSE reads its stored runs); without it in
    # --controllers, its runs from an earlier call with the same settings are used.
    controllers = [c for c in ORDER if c in args.controllers]
    out = Path(args.out)
    stored = out / "results.json"
    results: dict[str, list[dict]] = {}
    if stored.is_file():
        old = json.loads(stored.read_text())
        if old.get("overrides") == overrides and old.get("seeds") == args.seeds:
            results.update(old["results"])
    for c in controllers:
        results[c] = []
    for seed in range(args.seeds):
        for c in controllers:
            s = mod.run(RunOptions(controller=c, seed=seed, duration_s=args.duration, overrides=overrides, quiet=True))
            if s["joint_rmse_vs_ground_truth"] is None:
                raise SystemExit(f"no stored ground-truth run for seed {seed}: include ground_truth in --controllers")
            results[c].append(s)
            print(f"seed {seed} {c:<13} final EE {s['final_ee_error']:.4f} m  joint RMSE "
                  f"{s['joint_rmse_vs_ground_truth']:.4f}  max tilt {s['max_tilt_deg']:.1f} deg  "
                  f"fell {s['fell']}  RTI {s['rti_ms_median']:.1f}/{s['rti_ms_p99']:.1f} ms", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    stored.write_text(json.dumps({"machine": machine_line(), "overrides": overrides, "seeds": args.seeds,
                                  "results": results}, indent=1))
    controllers = [c for c in ORDER if c in results]
    print(f"\n{machine_line()}")
    print(f"{'controller':<13} {'median final EE [m]':>20} {'paper':>8} {'median joint RMSE':>18} {'falls':>6}")
    for c in controllers:
        ee = np.median([s["final_ee_error"] for s in results[c]])
        rmse = np.median([s["joint_rmse_vs_ground_truth"] for s in results[c]])
        falls = sum(s["fell"] for s in results[c])
        paper = PAPER_FINAL_EE.get(c)
        print(f"{c:<13} {ee:>20.4f} {paper if paper is not None else '-':>8} {rmse:>18.4f} {falls:>6}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [c for c in controllers if c != "ground_truth"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.boxplot([[s["joint_rmse_vs_ground_truth"] for s in results[c]] for c in others])
    ax.set_xticks(range(1, len(others) + 1), others)
    ax.set_ylabel("joint-position RMSE vs ground-truth MPC")
    ax.set_title(f"ballbot, test trajectory, {args.seeds} noise realizations")
    fig.tight_layout()
    fig.savefig(out / "joint_rmse_boxplot.png", dpi=110)
    print(f"wrote {out / 'results.json'} and {out / 'joint_rmse_boxplot.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
