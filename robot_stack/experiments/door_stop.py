"""Door stop on b1_z1_door: stop violations, tracking and RTI time of the mean-only and the cautious MPCs.

Every run has the door stop (--set mpc.door_stop.enabled=true, added by the experiment): a
stop on the hinge in the plant's scene, 3 deg above the reference's target angle (25.8 deg),
and the same limit as a soft MPC row. Controllers: nominal and multi-task (the row without a
back-off), multi-task cautious (the row backed off by beta * std of the door angle per stage,
the std propagated from the Kalman adapter's posterior P along the RTI iterate), the same with
the adapter's inflation (INFLATION_LEVEL: P grows when an innovation is inconsistent with it,
after a task switch) and nominal cautious (the nominal MPC backed off with a constant Var(e)).
beta's chance level and the constant variance are the [mpc.cautious] defaults, chosen on the
training tasks by `robot-stack experiment door-stop-selection` (never on a test task).

Tasks: the door protocol's test tasks (six box masses and the human run, 5 s, the ramp to
25.8 deg and hold) and a task that switches mid-run (door_box_switch: the 1.6 kg box replaced
by the 5.35 kg one at 3 s), whose reference closes the door part way after the switch and
opens it to the target again (SWITCH_POINTS, SWITCH_DURATION_S) so that the door moves under the
new box. Per controller and task over the seeds: stop violations (MPC ticks with the plant's
true door angle beyond the stop, summed over the seeds, the runs with any, the largest excess
in deg, impacts: arrivals at the stop), the door-angle tracking RMSE (deg, median [min, max])
and the RTI step's median (ms; with the back-off's propagation, part of the preparation).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robot_stack.experiments import records as rec
from robot_stack.experiments.door_friction_human import TEST_TASKS
from robot_stack.experiments.protocol import ExperimentOptions, RunKey, chosen

NAME = "door-stop"
SCENARIO = "b1_z1_door"
DEFAULT_SEEDS = 3
DEFAULT_DURATION_S = 5.0
SWITCH_TASK = ("Switch 1.6 -> 5.35 kg at 3 s", "door_box_switch")
TASKS = TEST_TASKS + (SWITCH_TASK,)
# open to the target (2.75 s), hold past the switch, close part way, open again and hold
SWITCH_POINTS = [[0.0, 0.0], [0.5, 0.0], [2.75, 0.45], [3.5, 0.45], [4.5, 0.25], [5.5, 0.45]]
SWITCH_DURATION_S = 7.0
INFLATION_LEVEL = 0.999            # the inflated variant's chi-square level (gamma = 10.8); fixed, not tuned
CONTROLLERS = ("nominal", "multitask", "multitask_cautious", "multitask_cautious_inflated", "nominal_cautious")
LABELS = {"nominal": "nominal", "multitask": "multi-task", "multitask_cautious": "multi-task cautious",
          "multitask_cautious_inflated": f"multi-task cautious, inflation {INFLATION_LEVEL}",
          "nominal_cautious": "nominal cautious (constant variance)"}
STOP = ["mpc.door_stop.enabled=true"]
FIGURES = ("model_key", "tracking_rmse_deg", "max_angle_deg", "door_stop_deg", "door_stop_violations",
           "door_stop_violation_max_deg", "door_stop_impacts", "rti_ms_median", "rti_ms_p99", "fell", "mpc_failures",
           "wbc_fallback_ticks")
TRACE_STRIDE = 2
VARIANCE_FROM_S = 1.0              # s, a run's median error variance phi' P phi is taken after this


def scenario_controller(controller: str) -> tuple[str, list[str]]:
    """(the scenario's controller name, the overrides of this experiment's variant)."""
    if controller == "multitask_cautious_inflated":
        return "multitask_cautious", [f"mpc.cautious.inflation_level={INFLATION_LEVEL}"]
    return controller, []


def run_overrides(key: RunKey, options: ExperimentOptions) -> tuple[list[str], float | None]:
    """(--set overrides, duration s) of one run: the stop, the variant's, the switching task's
    reference, then the sweep's own."""
    extra = list(STOP) + scenario_controller(key.controller)[1]
    duration = options.duration_s
    if key.task == SWITCH_TASK[1]:
        extra.append(f"reference.points={json.dumps(SWITCH_POINTS)}")
        duration = SWITCH_DURATION_S
    return extra + list(options.overrides), duration


def runs(options: ExperimentOptions) -> list[RunKey]:
    """controller x task x seed."""
    from robot_stack.scenarios import scenario

    scenario(SCENARIO).config(STOP + list(options.overrides))
    controllers = chosen(options.controllers, CONTROLLERS, "controller")
    tasks = chosen(options.tasks, [t for _, t in TASKS], "task")
    return [RunKey(NAME, c, t, s) for c in controllers for t in tasks for s in options.seed_range]


def model_of(key: RunKey) -> str:
    """The model a run trains on first use (the cautious ones share the base model)."""
    return "multitask" if key.controller.startswith("multitask") else "nominal"


def trace_path(out: Path, key_id: str) -> Path:
    """A run's traces (npz: t s, alpha_true rad, backoff (n, N+1) rad or empty, planned (n, N+1) rad)."""
    return Path(out) / "traces" / f"{key_id}.npz"


def run_once(key: RunKey, options: ExperimentOptions, overrides: list[str], duration_s: float | None,
             out: Path | None) -> dict:
    """One lockstep run's figures (FIGURES plus the back-off's summary); its traces to `out`."""
    from robot_stack.scenarios import RunOptions, scenario

    controller = scenario_controller(key.controller)[0]
    result = scenario(SCENARIO).run(RunOptions(controller=controller, task=key.task, seed=key.seed,
                                               duration_s=duration_s, overrides=overrides, quiet=True,
                                               save_plots=False))
    log, s = result.log, result.summary
    figures = {k: s[k] for k in FIGURES}
    figures["duration_s"] = float(log.t_s[-1]) if log.t_s.size else 0.0
    caution = log.caution
    if caution is not None:
        b_end = np.degrees(caution["backoff"][:, -2])   # the row's last stage, N - 1 (0.95 s ahead)
        late = caution["t"] >= VARIANCE_FROM_S
        figures.update(beta=caution["beta"], backoff_end_median_deg=float(np.median(b_end)),
                       backoff_end_max_deg=float(np.max(b_end)),
                       error_var_median=float(np.median(caution["error_var"][late, 0])) if late.any() else None)
        if key.task == SWITCH_TASK[1]:
            t = caution["t"]
            before = b_end[(t >= 2.0) & (t < 3.0)]
            after = b_end[(t >= 3.0) & (t < 5.5)]
            figures.update(backoff_end_before_switch_deg=float(np.median(before)) if before.size else None,
                           backoff_end_after_switch_max_deg=float(np.max(after)) if after.size else None)
    if out is not None:
        path = trace_path(out, key.id)
        path.parent.mkdir(parents=True, exist_ok=True)
        empty = np.zeros((0, 0))
        np.savez_compressed(path, t=log.t_s[::TRACE_STRIDE], alpha_true=log.object_q_true[::TRACE_STRIDE, 0],
                            alpha_des=log.object_ref[::TRACE_STRIDE, 0],
                            backoff=empty if caution is None else caution["backoff"][::TRACE_STRIDE],
                            planned=empty if caution is None else caution["planned"][::TRACE_STRIDE],
                            stage_dt=np.array(0.0 if caution is None else caution["dt"]))
    return figures


def run_one(key: RunKey, options: ExperimentOptions) -> dict:
    t0 = time.perf_counter()
    overrides, duration = run_overrides(key, options)
    return rec.new_record(key, run_once(key, options, overrides, duration, options.out), time.perf_counter() - t0)


# -- tables ------------------------------------------------------------------------------------
def violation_cell(rs: Sequence[dict]) -> str:
    """'ticks (runs with any / runs), largest deg; impacts' over the seeds' records."""
    if not rs:
        return "-"
    ticks = sum(int(r["door_stop_violations"]) for r in rs)
    runs_with = sum(int(r["door_stop_violations"]) > 0 for r in rs)
    largest = max(float(r["door_stop_violation_max_deg"]) for r in rs)
    impacts = sum(int(r["door_stop_impacts"]) for r in rs)
    return f"{ticks} ({runs_with}/{len(rs)}), {largest:.2f}; {impacts}"


def tables(records: Sequence[dict], task_labels: Sequence[tuple[str, str]], controllers_order: Sequence[str],
           labels: dict[str, str], row_of=lambda r: r["controller"]) -> str:
    """The violations, RMSE and RTI tables, a row per `row_of(record)` and a column per task."""
    tasks = [(label, t) for label, t in task_labels if rec.where(records, task=t)]
    rows_keys = rec.ordered((row_of(r) for r in records), controllers_order)

    def table(cell) -> str:
        rows = []
        for c in rows_keys:
            mine = [r for r in records if row_of(r) == c]
            n_seeds = len({r["seed"] for r in mine})
            rows.append([f"{labels.get(c, c)} ({n_seeds})", *(cell([r for r in mine if r["task"] == t]) for _, t in tasks)])
        return rec.markdown_table(["controller (seeds)", *(label for label, _ in tasks)], rows)

    out = ["Stop violations: ticks beyond the stop summed over the seeds (runs with any / runs), the largest "
           "excess in deg; impacts on the stop", "", table(violation_cell), "",
           "Door-angle tracking RMSE, deg, median [min, max]", "",
           table(lambda rs: rec.median_range(r["tracking_rmse_deg"] for r in rs)), "",
           "RTI step (preparation with the back-off's propagation + feedback), median of the runs' medians, ms", "",
           table(lambda rs: rec.fmt(rec.median(r["rti_ms_median"] for r in rs), 2) if rs else "-")]
    fell = [r["id"] for r in records if r["fell"]]
    out += ["", f"- runs that fell: {len(fell)} of {len(records)}" + (f" ({', '.join(fell)})" if fell else "")]
    return "\n".join(out)


def table(records: Sequence[dict]) -> str:
    text = tables(records, TASKS, CONTROLLERS, LABELS)
    betas = sorted({round(r["beta"], 4) for r in records if r.get("beta") is not None})
    lines = [f"- beta = {', '.join(f'{b:.3f}' for b in betas)} (the [mpc.cautious] level's quantile)"] if betas else []
    sw = [r for r in records if r["task"] == SWITCH_TASK[1] and r.get("backoff_end_before_switch_deg") is not None]
    for c in rec.ordered((r["controller"] for r in sw), CONTROLLERS):
        mine = [r for r in sw if r["controller"] == c]
        lines.append(f"- {LABELS.get(c, c)}, switching task: back-off at the row's last stage (0.95 s ahead) before the switch "
                     f"(2-3 s) median {rec.median(r['backoff_end_before_switch_deg'] for r in mine):.2f} deg, "
                     f"largest after it (3-5.5 s) median {rec.median(r['backoff_end_after_switch_max_deg'] for r in mine):.2f} deg")
    return text + ("\n" + "\n".join(lines) if lines else "")


def figures(records: Sequence[dict], options: ExperimentOptions) -> list[Path]:
    """The switching task's first seed: the door angle per controller with the stop, the cautious
    one's +- beta std band (the plan 10 stages ahead), and the back-off at the row's last stage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(options.out)
    sw = rec.where(records, task=SWITCH_TASK[1])
    if not sw:
        return []
    seed = min(r["seed"] for r in sw)
    os.makedirs(out, exist_ok=True)
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for c in rec.ordered((r["controller"] for r in sw), CONTROLLERS):
        r = next((r for r in sw if r["controller"] == c and r["seed"] == seed), None)
        if r is None or not trace_path(out, r["id"]).is_file():
            continue
        with np.load(trace_path(out, r["id"])) as f:
            line, = ax.plot(f["t"], np.degrees(f["alpha_true"]), label=LABELS.get(c, c))
            if f["backoff"].size:
                k = min(10, f["backoff"].shape[1] - 1)
                t_ahead = f["t"] + k * float(f["stage_dt"])
                mid, band = np.degrees(f["planned"][:, k]), np.degrees(f["backoff"][:, k])
                if c.startswith("multitask_cautious"):
                    ax.fill_between(t_ahead, mid - band, mid + band, color=line.get_color(), alpha=0.15)
                bx.plot(f["t"], np.degrees(f["backoff"][:, -2]), color=line.get_color(), label=LABELS.get(c, c))
            t_des, des = f["t"].copy(), f["alpha_des"].copy()
        stop = r["door_stop_deg"]
    ax.plot(t_des, np.degrees(des), "k--", lw=0.8, label="desired")
    ax.axhline(stop, color="k", lw=0.8)
    ax.set_ylim(-3.0, stop + 4.0)   # a run that fell leaves the band far outside
    ax.set_ylabel("door angle [deg]")
    ax.set_title(f"Box switched 1.6 -> 5.35 kg at 3 s (seed {seed}); band: +- beta std of the plan 0.5 s ahead")
    ax.legend(fontsize=7)
    bx.set_ylabel("back-off, stage N-1 (0.95 s) [deg]")
    bx.set_xlabel("t [s]")
    bx.axvline(3.0, color="k", lw=0.5)
    bx.legend(fontsize=7)
    for a in (ax, bx):
        a.grid(alpha=0.3)
    path = out / "door_stop_switch.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
