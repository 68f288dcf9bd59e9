"""The paper's door protocol (Sec. IV-C) on the b1_z1_door scenario, in simulation.

    python tools/b1_z1_door_experiment.py --seeds 10                 # friction + human table, Fig. 5
    python tools/b1_z1_door_experiment.py --spring --duration 12     # Fig. 8: multi-task K vs offset bias

Training (on first use, cached in out/models/b1_z1_door/): the scenario config's
training_tasks = the 1.6 kg and 5.35 kg boxes and one human-disturbance run, collected
under the nominal MPC. Test: six friction levels (0, 1.6, 2.5, 4.0, 5.35, 7.11 kg; the
0, 2.5, 4.0 and 7.11 kg levels are unseen, paper Tasks 1, 3, 4, 6) and one
human-disturbance run, each with --seeds noise realizations (the seed also draws the
human pushes). Per task: the door-angle tracking error alpha_des - alpha (RMSE over the
run, deg), median and range over the seeds, per controller.

Results go to --out (JSON, written after every run; --resume skips runs already there)
and the plots to --plots. Heavy: run it with `nice -n 10`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FRICTION_TASKS = [("Task 1 (0 kg, unseen)", "door_free"), ("Task 2 (1.6 kg)", "door_friction_1p6kg"),
                  ("Task 3 (2.5 kg, unseen)", "door_friction_2p5kg"), ("Task 4 (4.0 kg, unseen)", "door_friction_4kg"),
                  ("Task 5 (5.35 kg)", "door_friction_5p35kg"), ("Task 6 (7.11 kg, unseen)", "door_friction_7p11kg")]
HUMAN_TASK = ("Human disturbance", "door_human")
TEST_TASKS = FRICTION_TASKS + [HUMAN_TASK]
LABELS = {"nominal": "nominal", "ground_truth": "ground truth", "offset": "offset (B3)",
          "singletask": "single-task (B4, human run)", "multitask": "multi-task", "nn": "neural network"}


def _run(controller: str, task: str, seed: int, duration: float, overrides: list[str]):
    from robot_stack.scenarios import RunOptions
    from robot_stack.scenarios.b1_z1_door import run_with_result

    opts = RunOptions(controller=controller, task=task, seed=seed, duration_s=duration, overrides=overrides,
                      quiet=True)
    return run_with_result(opts)


def _load(path: Path) -> dict:
    if path.exists():
        return json.loads(path.read_text())
    return {"runs": {}, "traces": {}}


def _save(path: Path, results: dict) -> None:
    os.makedirs(path.parent, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(results))
    tmp.replace(path)


def protocol(args) -> dict:
    out = Path(args.out)
    results = _load(out) if args.resume else {"runs": {}, "traces": {}}
    results["config"] = {"seeds": args.seeds, "duration_s": args.duration, "controllers": args.controllers,
                         "overrides": args.set}
    t0 = time.perf_counter()
    for controller in args.controllers:
        for label, task in TEST_TASKS:
            for seed in range(args.seeds):
                key = f"{controller}|{task}|{seed}"
                if key in results["runs"]:
                    continue
                summary, r = _run(controller, task, seed, args.duration, args.set)
                results["runs"][key] = {k: summary[k] for k in (
                    "tracking_rmse", "tracking_rmse_deg", "final_error", "final_angle_deg", "closed_loop_cost",
                    "fell", "ee_force_max", "base_height_error_max", "mpc_failures", "wbc_fallback_ticks")}
                results["traces"][key] = {"t": r.t[::2].round(4).tolist(),
                                          "error_deg": np.degrees(r.alpha_des - r.alpha_true)[::2].round(4).tolist()}
                _save(out, results)
                print(f"{key}: rmse {summary['tracking_rmse_deg']:.3f} deg, final {summary['final_angle_deg']:.2f} deg,"
                      f" fell {summary['fell']} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return results


def table(results: dict, controllers: list[str], seeds: int) -> str:
    """Markdown: median [min, max] door-angle tracking RMSE (deg) over the seeds, per task."""
    head = "| controller (seeds) | " + " | ".join(label for label, _ in TEST_TASKS) + " |"
    lines = [head, "|---" * (len(TEST_TASKS) + 1) + "|"]
    for c in controllers:
        cells = []
        n_seeds = len({k.split("|")[2] for k in results["runs"] if k.startswith(c + "|")})
        for _, task in TEST_TASKS:
            vals = [results["runs"][f"{c}|{task}|{s}"]["tracking_rmse_deg"] for s in range(seeds)
                    if f"{c}|{task}|{s}" in results["runs"]]
            cells.append(f"{np.median(vals):.2f} [{min(vals):.2f}, {max(vals):.2f}]" if vals else "-")
        lines.append(f"| {LABELS.get(c, c)} ({n_seeds}) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def verdict(results: dict, seeds: int) -> list[str]:
    """Per test task: is the multi-task median RMSE below the nominal one, and in how many seeds."""
    lines = []
    for label, task in TEST_TASKS:
        pairs = [(results["runs"][f"multitask|{task}|{s}"]["tracking_rmse"], results["runs"][f"nominal|{task}|{s}"]["tracking_rmse"])
                 for s in range(seeds) if f"multitask|{task}|{s}" in results["runs"] and f"nominal|{task}|{s}" in results["runs"]]
        if not pairs:
            continue
        m, n = np.array(pairs).T
        lines.append(f"{label}: multi-task median {np.degrees(np.median(m)):.2f} deg vs nominal "
                     f"{np.degrees(np.median(n)):.2f} deg; lower in {int(np.sum(m < n))}/{len(pairs)} seeds")
    fell = [k for k, v in results["runs"].items() if v["fell"]]
    lines.append(f"runs that fell: {len(fell)} of {len(results['runs'])}" + (f" ({fell})" if fell else ""))
    return lines


def figure5(results: dict, seeds: int, folder: Path) -> list[str]:
    """Tracking error over time (mean over seeds) per friction task: multi-task left, nominal right;
    and the human-disturbance run of seed 0, multi-task vs nominal (paper Figs. 5 and 6)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    files = []

    def mean_trace(c, task, only_seed=None):
        which = range(seeds) if only_seed is None else [only_seed]
        tr = [results["traces"][f"{c}|{task}|{s}"] for s in which if f"{c}|{task}|{s}" in results["traces"]]
        if not tr:
            return None, None
        n = min(len(x["t"]) for x in tr)
        return np.array(tr[0]["t"][:n]), np.mean([x["error_deg"][:n] for x in tr], axis=0)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, c in zip(axes, ("multitask", "nominal")):
        for label, task in FRICTION_TASKS:
            t, e = mean_trace(c, task)
            if t is not None:
                ax.plot(t, e, label=label)
        ax.set_title(f"{LABELS[c]} MPC"), ax.set_xlabel("t [s]"), ax.grid(alpha=0.3)
    axes[0].set_ylabel("door angle tracking error [deg]")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Door pulling with added friction (mean over {seeds} seeds)")
    files.append(str(folder / "fig5_friction_tracking_error.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c, style in (("multitask", "-"), ("nominal", "--")):
        t, e = mean_trace(c, HUMAN_TASK[1], only_seed=0)   # one run: the pushes differ per seed
        if t is not None:
            ax.plot(t, e, style, label=f"{LABELS[c]} MPC")
    ax.set_xlabel("t [s]"), ax.set_ylabel("tracking error [deg]"), ax.grid(alpha=0.3), ax.legend()
    ax.set_title("Human disturbance (seed 0: the same pushes for both)")
    files.append(str(folder / "fig6_human_tracking_error.png"))
    fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)
    return files


def spring(args) -> dict:
    """door_spring (unseen): multi-task vs offset; K and bias over time and their late rate of change."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = json.dumps(json.loads(args.spring_reference))
    overrides = list(args.set) + [f"reference.points={points}"]
    out, traces = {}, {}
    for c in ("multitask", "offset"):
        rates, rates_max, finals = [], [], []
        for seed in range(args.spring_seeds):
            summary, r = _run(c, "door_spring", seed, args.duration, overrides)
            late = r.t >= r.t[-1] - args.late_s
            # dK/dt over the last late_s seconds (a least-squares slope per component): its norm and
            # its largest component
            slopes = np.atleast_1d(np.polyfit(r.t[late], r.k[late], 1)[0])
            rates.append(float(np.linalg.norm(slopes)))
            rates_max.append(float(np.max(np.abs(slopes))))
            finals.append(summary)
            if seed == 0:
                traces[c] = r
            print(f"spring {c} seed {seed}: rmse {summary['tracking_rmse_deg']:.2f} deg, |dK/dt| late {rates[-1]:.4f}/s,"
                  f" fell {summary['fell']}", flush=True)
        out[c] = {"k_rate_late_median": float(np.median(rates)), "k_rate_late": rates,
                  "k_rate_late_max_component_median": float(np.median(rates_max)),
                  "tracking_rmse_deg": [s["tracking_rmse_deg"] for s in finals],
                  "fell": [s["fell"] for s in finals], "k_final_seed0": traces[c].k[-1].tolist(),
                  "k_norm_final_seed0": float(np.linalg.norm(traces[c].k[-1]))}
    folder = Path(args.plots)
    os.makedirs(folder, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    r = traces["multitask"]
    axes[0].plot(r.t, r.k)
    axes[0].set_title("multi-task MPC: task parameters K"), axes[0].set_xlabel("t [s]")
    r = traces["offset"]
    axes[1].plot(r.t, r.k[:, 0])
    axes[1].set_title("offset MPC: adaptive bias [rad/s^2]"), axes[1].set_xlabel("t [s]")
    for c, style in (("multitask", "-"), ("offset", "--")):
        axes[2].plot(traces[c].t, np.degrees(traces[c].alpha_true), style, label=LABELS[c])
    axes[2].plot(traces["offset"].t, np.degrees(traces["offset"].alpha_des), ":", label="desired")
    axes[2].set_title("door angle [deg]"), axes[2].set_xlabel("t [s]"), axes[2].legend(fontsize=8)
    fig.tight_layout()
    out["plot"] = str(folder / "fig8_spring_parameters.png")
    fig.savefig(out["plot"], dpi=120), plt.close(fig)
    out["late_s"] = args.late_s
    out["duration_s"] = args.duration
    out["reference"] = json.loads(args.spring_reference)
    Path(args.spring_out).write_text(json.dumps(out, indent=1))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--controllers", nargs="+", default=["nominal", "multitask", "offset"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario config override")
    ap.add_argument("--out", default="out/experiments/b1_z1_door/protocol.json")
    ap.add_argument("--plots", default="out/experiments/b1_z1_door")
    ap.add_argument("--resume", action="store_true", help="keep the runs already in --out")
    ap.add_argument("--report-only", action="store_true", help="table and plots from --out (and --merge), no runs")
    ap.add_argument("--merge", nargs="*", default=[], help="further result files to merge into the report")
    ap.add_argument("--spring", action="store_true", help="the spring comparison (multi-task vs offset)")
    ap.add_argument("--spring-seeds", type=int, default=3)
    ap.add_argument("--spring-reference", default="[[0.0, 0.0], [0.5, 0.0], [3.1, 0.52], [5.0, 0.52], "
                                                  "[6.3, 0.26], [7.6, 0.52], [8.9, 0.26], [10.2, 0.52]]",
                    help="[time s, angle rad] points of the spring run's reference (JSON)")
    ap.add_argument("--late-s", type=float, default=2.0, help="window (s) at the end for the K rate of change")
    ap.add_argument("--spring-out", default="out/experiments/b1_z1_door/spring.json")
    args = ap.parse_args()
    if args.seeds < 1 or args.duration <= 0.0:
        ap.error("--seeds must be >= 1 and --duration > 0")
    os.chdir(ROOT)
    if args.spring:
        out = spring(args)
        print(json.dumps({c: {k: v for k, v in out[c].items() if k != "k_final_seed0"} for c in ("multitask", "offset")},
                         indent=1))
        print(f"plot: {out['plot']}")
        return 0
    results = _load(Path(args.out)) if args.report_only else protocol(args)
    for extra in args.merge:
        more = _load(Path(extra))
        results["runs"].update(more["runs"])
        results["traces"].update(more["traces"])
    print(table(results, args.controllers, args.seeds))
    print("\n".join(verdict(results, args.seeds)))
    for f in figure5(results, args.seeds, Path(args.plots)):
        print(f"plot: {f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
