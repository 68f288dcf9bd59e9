"""Paper Fig. 8 on b1_z1_door: on the unseen spring door, does the multi-task K settle where the offset's bias drifts?

The door_spring task (a spring on the hinge, unseen in training) with a reference that opens,
holds, closes part way and opens again (REFERENCE_POINTS, [time s, angle rad], replacing the
config's [reference] points; a --set reference.points=... overrides it), the same models as the
door protocol. Per controller (multi-task, offset) and seed: the rate of change of the adapted
parameters over the last LATE_S seconds (a least-squares slope per component of K: its norm and
its largest component, 1/s), |K| at the end, the door-angle tracking RMSE (deg) and falls;
medians over the seeds. Figure: K of the multi-task MPC, the offset's bias and the door angles of
the first seed.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robot_stack.experiments import records as rec
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen

NAME = "door-spring"
SCENARIO = "b1_z1_door"
TASK = "door_spring"
DEFAULT_SEEDS = 3
DEFAULT_DURATION_S = 12.0
CONTROLLERS = ("multitask", "offset")
LABELS = {"multitask": "multi-task", "offset": "offset (B3)"}
REFERENCE_POINTS = [[0.0, 0.0], [0.5, 0.0], [3.1, 0.52], [5.0, 0.52], [6.3, 0.26], [7.6, 0.52], [8.9, 0.26],
                    [10.2, 0.52]]
LATE_S = 2.0                       # s, the window at the end for the rate of change of K


def overrides(options: ExperimentOptions) -> list[str]:
    """The spring run's reference, then the sweep's --set overrides."""
    return [f"reference.points={json.dumps(REFERENCE_POINTS)}", *options.overrides]


def runs(options: ExperimentOptions) -> list[RunKey]:
    """controller x seed on door_spring."""
    from robot_stack.scenarios import scenario

    scenario(SCENARIO).config(overrides(options))
    chosen(options.tasks, [TASK], "task")
    controllers = chosen(options.controllers, CONTROLLERS, "controller")
    return [RunKey(NAME, c, TASK, s) for c in controllers for s in options.seed_range]


def trace_path(out: Path, key_id: str) -> Path:
    """Where a run's traces are kept (npz: t [s], k, alpha_true, alpha_des [rad])."""
    return Path(out) / "traces" / f"{key_id}.npz"


def late_rates(t: np.ndarray, k: np.ndarray, late_s: float) -> tuple[float, float]:
    """(norm, largest |component|) of the least-squares slope of K over the last late_s seconds [1/s]."""
    late = t >= t[-1] - late_s
    slopes = np.atleast_1d(np.polyfit(t[late], k[late], 1)[0])
    return float(np.linalg.norm(slopes)), float(np.max(np.abs(slopes)))


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    """One lockstep run on the spring door; the late K rates, |K| at the end, tracking, falls; its traces."""
    from robot_stack.scenarios import RunOptions, scenario

    t0 = time.perf_counter()
    result = scenario(SCENARIO).run(RunOptions(controller=key.controller, task=key.task, seed=key.seed,
                                               duration_s=options.duration_s, overrides=overrides(options),
                                               quiet=True, save_plots=False))
    log, s = result.log, result.summary
    rate, rate_max = late_rates(log.t_s, log.k, LATE_S)
    path = trace_path(options.out, key.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, t=log.t_s, k=log.k, alpha_true=log.object_q_true[:, 0], alpha_des=log.object_ref[:, 0])
    figures = {"k_rate_late": rate, "k_rate_late_max_component": rate_max, "k_final": s["k_final"],
               "k_norm_final": float(np.linalg.norm(log.k[-1])), "late_s": LATE_S,
               **{k: s[k] for k in ("tracking_rmse_deg", "closed_loop_cost", "fell", "mpc_failures", "model_key")}}
    return rec.new_record(key, figures, time.perf_counter() - t0)


def table(records: Sequence[dict]) -> str:
    """Per controller: medians over the seeds of the late K rates and |K| at the end; tracking RMSE
    median [min, max]; falls."""
    rows = []
    for c in rec.ordered((r["controller"] for r in records), CONTROLLERS):
        rs = rec.where(records, controller=c)
        rows.append([f"{LABELS.get(c, c)} ({len(rs)})", rec.fmt(rec.median(r["k_rate_late"] for r in rs)),
                     rec.fmt(rec.median(r["k_rate_late_max_component"] for r in rs)),
                     rec.fmt(rec.median(r["k_norm_final"] for r in rs), 3),
                     rec.median_range(r["tracking_rmse_deg"] for r in rs), sum(bool(r["fell"]) for r in rs)])
    late = sorted({r["late_s"] for r in records})
    return rec.markdown_table(
        ["controller (seeds)", f"median \\|dK/dt\\| over the last {'/'.join(f'{x:g}' for x in late)} s [1/s]",
         "median largest \\|dK_j/dt\\| [1/s]", "median \\|K\\| at the end", "tracking RMSE [deg]", "falls"], rows)


def figures(records: Sequence[dict], options: ExperimentOptions) -> list[Path]:
    """fig8: K of the multi-task MPC, the offset's bias, and the door angles (first seed of each)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(options.out)
    traces = {}
    for c in CONTROLLERS:
        rs = sorted(rec.where(records, controller=c), key=lambda r: r["seed"])
        if rs and trace_path(out, rs[0]["id"]).is_file():
            with np.load(trace_path(out, rs[0]["id"])) as f:
                traces[c] = {k: f[k] for k in f.files}
    if not traces:
        return []
    os.makedirs(out, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    if "multitask" in traces:
        axes[0].plot(traces["multitask"]["t"], traces["multitask"]["k"])
    axes[0].set_title("multi-task MPC: task parameters K")
    if "offset" in traces:
        axes[1].plot(traces["offset"]["t"], traces["offset"]["k"][:, 0])
    axes[1].set_title("offset MPC: adaptive bias [rad/s^2]")
    for c, style in (("multitask", "-"), ("offset", "--")):
        if c in traces:
            axes[2].plot(traces[c]["t"], np.degrees(traces[c]["alpha_true"]), style, label=LABELS[c])
    first = next(iter(traces.values()))
    axes[2].plot(first["t"], np.degrees(first["alpha_des"]), ":", label="desired")
    axes[2].set_title("door angle [deg]")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    path = out / "fig8_spring_parameters.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
