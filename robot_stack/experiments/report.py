"""`robot-stack report [DIR] [--out FILE]`: every experiment's records beside the paper's numbers.

    robot-stack report [DIR] [--out FILE] [--resamples N] [--bootstrap-seed K]

Reads each <DIR>/<folder>/records.jsonl (DIR default docs/results) and writes one markdown file
(default <DIR>/report.md) and its PNGs beside it. Per table or figure of the paper's results
section that has records: our numbers beside the paper's (paper_numbers.py); the ratios that carry
its claims (each controller's figure over nominal's, ours and the paper's); medians with a
percentile-bootstrap 95 % interval over the seeds; paired per-seed comparisons (multi-task vs each
baseline: in how many of the seeds both ran on a task multi-task's figure is lower); and the
provenance of each sweep: command, config hash, commit, date and machine (from its records and
its <NAME>.md). An experiment without records gets a line naming the command that produces them.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robot_stack.experiments import paper_numbers as paper
from robot_stack.experiments import records as rec

DEFAULT_DIR = Path("docs") / "results"
REPORT_FILE = "report.md"
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
BOOTSTRAP_LEVEL = 0.95
REFERENCE = "ground_truth"
#: load-table2's rows in the paper's order (the single-task MPC trained on Task m is singletask@<task m>)
TABLE2_ORDER = ("nominal", *(f"singletask@{t}" for m, t in paper.TABLE2_TASKS.items() if m != "4"), "offset",
                "multitask", "nn")
#: the sections in the paper's order (Sec. IV-A load, IV-B ballbot, IV-C door), then our sweeps
ORDER = ("load-table2", "load-table3", "load-training-seeds", "ballbot-table4", "door-friction-human",
         "door-spring", "ballbot-sigma-q")
LABELS = {"nominal": "nominal", "ground_truth": "ground truth", "offset": "offset", "multitask": "multi-task",
          "nn": "neural network", "singletask": "single-task", "multitask6": "multi-task (6)",
          "multitask9": "multi-task (9)", "nn9": "neural network (9)", "nn20": "neural network (20)",
          **{f"singletask@{t}": f"single-task ({m})" for m, t in paper.TABLE2_TASKS.items() if m != "4"}}


# -- statistics ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Interval:
    """A median over seeds and its percentile-bootstrap interval (NaN without values)."""

    median: float
    low: float
    high: float
    n: int

    def text(self, digits: int = 4) -> str:
        """'median [low, high] (n)', '-' without values."""
        if not self.n:
            return "-"
        return f"{rec.fmt(self.median, digits)} [{rec.fmt(self.low, digits)}, {rec.fmt(self.high, digits)}] ({self.n})"


def bootstrap_median(values: Iterable[Any], level: float = BOOTSTRAP_LEVEL, resamples: int = BOOTSTRAP_RESAMPLES,
                     seed: int = BOOTSTRAP_SEED) -> Interval:
    """The median of the finite values and its percentile-bootstrap interval at `level` (0..1): the
    (1 - level)/2 and (1 + level)/2 quantiles of the medians of `resamples` resamples drawn with
    replacement (numpy Generator seeded with `seed`, so the same values give the same interval)."""
    v = rec.finite(values)
    if not v.size:
        return Interval(math.nan, math.nan, math.nan, 0)
    rng = np.random.default_rng(seed)
    medians = np.median(v[rng.integers(0, v.size, size=(resamples, v.size))], axis=1)
    low, high = np.quantile(medians, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return Interval(float(np.median(v)), float(low), float(high), int(v.size))


@dataclass(frozen=True)
class Pairs:
    """A paired per-seed comparison: seeds where one controller's figure is lower (wins), higher
    (losses), of the n seeds both ran with a finite figure."""

    wins: int
    losses: int
    n: int

    def text(self) -> str:
        """'wins of n' (and the ties), '-' without pairs."""
        if not self.n:
            return "-"
        ties = self.n - self.wins - self.losses
        return f"{self.wins} of {self.n}" + (f" ({ties} tied)" if ties else "")


def _by_seed(records: Iterable[dict[str, Any]], figure: str) -> dict[Any, float]:
    out = {}
    for r in records:
        v = rec.finite([r.get(figure)])
        if v.size:
            out[r["seed"]] = float(v[0])
    return out


def paired_wins(records: Sequence[dict[str, Any]], controller: str, baseline: str, figure: str,
                task: str | None = None) -> Pairs:
    """How often `controller`'s `figure` is lower than `baseline`'s on the same task and seed (all
    tasks when `task` is None; lower is better)."""
    tasks = [task] if task is not None else rec.ordered((r["task"] for r in records), [])
    wins = losses = n = 0
    for t in tasks:
        mine = _by_seed(rec.where(records, task=t, controller=controller), figure)
        theirs = _by_seed(rec.where(records, task=t, controller=baseline), figure)
        for s in mine.keys() & theirs.keys():
            n += 1
            wins += mine[s] < theirs[s]
            losses += mine[s] > theirs[s]
    return Pairs(wins, losses, n)


def ratio(value: float | None, nominal: float | None) -> float:
    """value / nominal; NaN when either is missing or nominal is not > 0 (no ratio to a zero or
    negative reference)."""
    if value is None or nominal is None or not (math.isfinite(value) and math.isfinite(nominal)) or nominal <= 0:
        return math.nan
    return value / nominal


# -- the report's parts --------------------------------------------------------------------
@dataclass
class Context:
    """What a section reads: its records and folder, every experiment's records, where PNGs go."""

    name: str
    folder: Path
    records: list[dict[str, Any]]
    all_records: dict[str, list[dict[str, Any]]]
    out_dir: Path
    resamples: int = BOOTSTRAP_RESAMPLES
    seed: int = BOOTSTRAP_SEED
    figures: list[Path] = field(default_factory=list)

    def interval(self, values: Iterable[Any]) -> Interval:
        return bootstrap_median(values, resamples=self.resamples, seed=self.seed)

    def png(self, what: str) -> Path:
        return self.out_dir / f"report_{self.folder.name}_{what}.png"

    def add_figure(self, path: Path | None) -> None:
        if path is not None:
            self.figures.append(path)


def _label(controller: str) -> str:
    return LABELS.get(controller, controller)


def _controllers(records: Sequence[dict[str, Any]], order: Sequence[str], reference: bool = False) -> list[str]:
    found = rec.ordered((r["controller"] for r in records), order)
    return found if reference else [c for c in found if c != REFERENCE]


def _wins_table(records: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]], tasks: Sequence[tuple[str, str]],
                figure: str) -> str:
    """Rows 'A vs B', a column per (label, task) and one of all tasks: A's wins of the seeds both ran."""
    rows = [[f"{_label(a)} vs {_label(b)}", *(paired_wins(records, a, b, figure, t).text() for _, t in tasks),
             paired_wins(records, a, b, figure).text()] for a, b in pairs]
    return rec.markdown_table(["paired per seed", *(label for label, _ in tasks), "all tasks"], rows)


def _multitask_pairs(controllers: Sequence[str]) -> list[tuple[str, str]]:
    """(each multi-task controller, each other non-reference controller)."""
    mine = [c for c in controllers if c.startswith("multitask")]
    return [(m, b) for m in mine for b in controllers if b != REFERENCE and not b.startswith("multitask")]


def _boxplot(path: Path, groups: Sequence[tuple[str, Sequence[tuple[str, Sequence[float]]]]], ylabel: str,
             title: str, paper_marks: dict[tuple[str, str], float] | None = None) -> Path | None:
    """One subplot per (group title, [(box label, values)]) with boxes; the paper's value of (group,
    label) as a red cross where `paper_marks` has one. Written to `path` (PNG); None without a box."""
    groups = [(g, boxes) for g, boxes in groups if boxes]
    if not groups:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(groups), figsize=(max(4.0, 3.2 * len(groups)), 4.0), squeeze=False)
    for ax, (group, boxes) in zip(axes[0], groups):
        ax.boxplot([d if d.size else [math.nan] for d in (rec.finite(v) for _, v in boxes)])
        ax.set_xticks(range(1, len(boxes) + 1), [label for label, _ in boxes], rotation=35, ha="right", fontsize=8)
        for i, (label, _) in enumerate(boxes, start=1):
            mark = (paper_marks or {}).get((group, label))
            if mark is not None:
                ax.plot([i], [mark], "rx")
        ax.set_title(group, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(ylabel)
    if paper_marks:
        axes[0][0].plot([], [], "rx", label="paper")
        axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- sections ------------------------------------------------------------------------------
def _table2(ctx: Context) -> list[str]:
    records = ctx.records
    tasks = [(f"Task {m}", t) for m, t in paper.TABLE2_TASKS.items() if rec.where(records, task=t)]
    controllers = _controllers(records, TABLE2_ORDER)
    stats = {(c, t): ctx.interval(rec.regrets(records, t, c)) for c in controllers for _, t in tasks}
    header = ["controller"] + [f"{label} {side}" for label, _ in tasks for side in ("ours", "paper")]
    values = [[_label(c)] + [cell for _, t in tasks for cell in
                             (stats[c, t].text(), rec.fmt(paper.TABLE2.get(c, {}).get(t)))] for c in controllers]
    ratios = []
    for c in controllers:
        if c == "nominal":
            continue
        row = [_label(c)]
        for _, t in tasks:
            nominal = stats.get(("nominal", t), Interval(math.nan, math.nan, math.nan, 0)).median
            row += [rec.fmt(ratio(stats[c, t].median, nominal), 3),
                    rec.fmt(ratio(paper.TABLE2.get(c, {}).get(t), paper.TABLE2["nominal"][t]), 3)]
        ratios.append(row)
    lines = ["Median closed-loop cost regret J - J(ground truth) over the seeds, bootstrap 95 % interval and "
             "seed count in brackets; the paper's Table II beside it:", "", rec.markdown_table(header, values), "",
             "Regret over nominal's (median / nominal's median; below 1: better than nominal):", "",
             rec.markdown_table(header, ratios), ""]
    pairs = _multitask_pairs(controllers)
    if pairs:
        lines += ["Multi-task's closed-loop cost lower than the baseline's, on the same task and seed:", "",
                  _wins_table(records, pairs, tasks, "closed_loop_cost"), ""]
    unseen = paper.TABLE2_TASKS["4"]
    if rec.where(records, task=unseen):
        rows = []
        for c, (lo, hi) in paper.TABLE2_TASK4_RANGE.items():
            ours = rec.finite(rec.regrets(records, unseen, c))
            mine = (f"[{rec.fmt(ours.min())}, {rec.fmt(ours.max())}] (width {rec.fmt(ours.max() - ours.min())})"
                    if ours.size else "-")
            rows.append([_label(c), mine, f"[{rec.fmt(lo)}, {rec.fmt(hi)}] (width {rec.fmt(hi - lo)})"])
        lines += ["Task 4 (unseen): the range [min, max] of the regret over the seeds (the paper's from its text):",
                  "", rec.markdown_table(["controller", "ours", "paper"], rows), ""]
    groups = [(label, [(_label(c), rec.regrets(records, t, c)) for c in controllers
                       if rec.where(records, task=t, controller=c)]) for label, t in tasks]
    marks = {(label, _label(c)): paper.TABLE2[c][t] for label, t in tasks for c in controllers
             if t in paper.TABLE2.get(c, {})}
    if groups:
        ctx.add_figure(_boxplot(ctx.png("regret"), groups, "closed-loop cost regret",
                                    "Table II: regret vs ground truth per seed", marks))
    return lines


def _table3(ctx: Context) -> list[str]:
    from robot_stack.experiments import load_table3

    records = ctx.records
    tasks = rec.ordered((r["task"] for r in records), [])
    controllers = _controllers(records, load_table3.CONTROLLERS)
    lines: list[str] = []
    groups = []
    marks = {}
    for t in tasks:
        first = rec.where(records, task=t)[0]
        is_paper_task = (first.get("a"), first.get("b")) == paper.TABLE3_TEST_AB
        stats = {c: ctx.interval(rec.regrets(records, t, c)) for c in controllers}
        nominal = stats["nominal"].median if "nominal" in stats else math.nan
        rows = []
        for c in controllers:
            r = rec.regrets(records, t, c)
            p_med, p75, p25 = paper.TABLE3.get(c, (None, None, None)) if is_paper_task else (None, None, None)
            p_nominal = paper.TABLE3["nominal"][0] if is_paper_task else None
            rows.append([_label(c), stats[c].text(), rec.fmt(rec.quantile(r, 0.75)), rec.fmt(rec.quantile(r, 0.25)),
                         rec.fmt(p_med), rec.fmt(p75), rec.fmt(p25),
                         "-" if c == "nominal" else rec.fmt(ratio(stats[c].median, nominal), 3),
                         "-" if c == "nominal" else rec.fmt(ratio(p_med, p_nominal), 3)])
            if is_paper_task and p_med is not None:
                marks[(t, _label(c))] = p_med
        header = ["controller", "median ours [95 %] (seeds)", "75 % ours", "25 % ours", "median paper", "75 % paper",
                  "25 % paper", "over nominal ours", "over nominal paper"]
        where = (f"the paper's test task (a, b) = {paper.TABLE3_TEST_AB}" if is_paper_task
                 else "not the paper's test task: no paper numbers")
        lines += [f"Task `{t}` ({where}): regret J - J(ground truth) over the seeds (the paper's 75 % / 25 % "
                  "columns as printed):", "", rec.markdown_table(header, rows), ""]
        groups.append((t, [(_label(c), rec.regrets(records, t, c)) for c in controllers
                           if rec.where(records, task=t, controller=c)]))
    pairs = _multitask_pairs(controllers)
    if pairs:
        lines += ["Multi-task's closed-loop cost lower than the baseline's, on the same task and seed:", "",
                  _wins_table(records, pairs, [(t, t) for t in tasks], "closed_loop_cost"), ""]
    if groups:
        ctx.add_figure(_boxplot(ctx.png("regret"), groups, "closed-loop cost regret",
                                    "Table III: regret vs ground truth per seed", marks))
    return lines


def _nominal_regret(all_records: dict[str, list[dict[str, Any]]], experiment: str, task: str) -> float:
    """Median regret of the nominal MPC on `task` in another experiment's records (NaN if none)."""
    return rec.median(rec.regrets(all_records.get(experiment, []), task, "nominal"))


def _training_seeds(ctx: Context) -> list[str]:
    records = ctx.records
    training_seeds = sorted({r["training_seed"] for r in records if r.get("training_seed") is not None})
    rows = []
    for c in _controllers(records, ("multitask", "multitask6", "multitask9")):
        for t in rec.ordered((r["task"] for r in rec.where(records, controller=c)), paper.TABLE2_TASKS.values()):
            per_seed = []
            for k in training_seeds:
                mine = [r for r in records if r.get("training_seed") in (k, None)]
                v = rec.finite(rec.regrets(mine, t, c))
                if v.size:
                    per_seed.append(float(np.median(v)))
            if not per_seed:
                continue
            first = rec.where(records, controller=c, task=t)[0]
            if first.get("table") == 2:
                p, p_nominal = paper.TABLE2.get(c, {}).get(t), paper.TABLE2["nominal"].get(t)
                row, source = f"{_label(c)} (E = 3), Table II", "load-table2"
            else:
                on_paper_task = (first.get("a"), first.get("b")) == paper.TABLE3_TEST_AB
                p = paper.TABLE3.get(c, (None,))[0] if on_paper_task else None
                p_nominal = paper.TABLE3["nominal"][0] if on_paper_task else None
                row, source = f"{_label(c)}, Table III", "load-table3"
            med = float(np.median(per_seed))
            rows.append([row, t, rec.fmt(p), rec.median_range(per_seed, 4), str(len(per_seed)),
                         rec.fmt((max(per_seed) - min(per_seed)) / abs(med), 3) if med else "-",
                         rec.fmt(ratio(med, _nominal_regret(ctx.all_records, source, t)), 3),
                         rec.fmt(ratio(p, p_nominal), 3)])
    header = ["row", "task", "paper", "ours: median [min, max] over training seeds", "training seeds",
              "(max - min) / median", "over nominal ours", "over nominal paper"]
    return ["Per training seed the median regret over the noise seeds; across the training seeds their "
            "median and range beside the paper's single number (our nominal's median regret from "
            "load-table2 / load-table3 in the same folder, '-' without it):", "",
            rec.markdown_table(header, rows), ""]


def _table4(ctx: Context) -> list[str]:
    from robot_stack.experiments import ballbot_table4

    records = ctx.records
    controllers = _controllers(records, ballbot_table4.ORDER, reference=True)
    ee = {c: ctx.interval(r["final_ee_error"] for r in rec.where(records, controller=c)) for c in controllers}
    joint = {c: ctx.interval(r["joint_rmse_vs_ground_truth"] for r in rec.where(records, controller=c))
             for c in controllers}
    nominal_ee = ee["nominal"].median if "nominal" in ee else math.nan
    nominal_joint = joint["nominal"].median if "nominal" in joint else math.nan
    rows = []
    for c in controllers:
        rs = rec.where(records, controller=c)
        p = paper.TABLE4_FINAL_EE_M.get(c)
        rows.append([_label(c), ee[c].text(), rec.fmt(p), rec.fmt(ratio(ee[c].median, nominal_ee), 3),
                     rec.fmt(ratio(p, paper.TABLE4_FINAL_EE_M["nominal"]), 3),
                     "-" if c == REFERENCE else joint[c].text(),
                     "-" if c == REFERENCE else rec.fmt(ratio(joint[c].median, nominal_joint), 3),
                     f"{sum(bool(r.get('fell')) for r in rs)} of {len(rs)}"])
    header = ["controller", "final EE error [m] ours [95 %] (seeds)", "paper Table IV [m]", "over nominal ours",
              "over nominal paper", "joint RMSE vs ground truth [95 %] (seeds)", "joint RMSE over nominal", "fell"]
    tasks = [(t, t) for t in rec.ordered((r["task"] for r in records), [])]
    lines = ["Median final end-effector error and joint RMSE against the ground-truth run over the seeds "
             "(the paper's Fig. 4 box plot has no printed numbers):", "", rec.markdown_table(header, rows), ""]
    pairs = _multitask_pairs(controllers)
    if pairs:
        lines += ["Multi-task's joint RMSE vs ground truth lower than the baseline's, same seed:", "",
                  _wins_table(records, pairs, tasks, "joint_rmse_vs_ground_truth"), "",
                  "Multi-task's final end-effector error lower than the baseline's, same seed:", "",
                  _wins_table(records, pairs, tasks, "final_ee_error"), ""]
    others = [c for c in controllers if c != REFERENCE]
    if others:
        groups = [("joint RMSE vs ground truth", [(_label(c), [r["joint_rmse_vs_ground_truth"] for r in
                                                               rec.where(records, controller=c)]) for c in others])]
        ctx.add_figure(_boxplot(ctx.png("joint_rmse"), groups, "joint-position RMSE vs ground-truth MPC",
                                    "Fig. 4: ballbot joint RMSE per seed"))
    return lines


def _door(ctx: Context) -> list[str]:
    from robot_stack.experiments import door_friction_human as door

    records = ctx.records
    tasks = [(label, t) for label, t in door.TEST_TASKS if rec.where(records, task=t)]
    controllers = _controllers(records, door.DEFAULT_CONTROLLERS + door.CONTROLLERS, reference=True)
    stats = {(c, t): ctx.interval(r["tracking_rmse_deg"] for r in rec.where(records, controller=c, task=t))
             for c in controllers for _, t in tasks}
    header = ["controller", *(label for label, _ in tasks)]
    values = [[_label(c), *(stats[c, t].text(2) for _, t in tasks)] for c in controllers]
    ratios = [[_label(c), *(rec.fmt(ratio(stats[c, t].median, stats[("nominal", t)].median), 3)
                            if ("nominal", t) in stats else "-" for _, t in tasks)]
              for c in controllers if c != "nominal"]
    lines = ["Door-angle tracking RMSE [deg] over the seeds, bootstrap 95 % interval and seed count in "
             "brackets (the paper's Figs. 5 and 6 are hardware traces: no numbers to set beside):", "",
             rec.markdown_table(header, values), "",
             "Tracking RMSE over nominal's (median / nominal's median; below 1: better than nominal):", "",
             rec.markdown_table(header, ratios), ""]
    pairs = _multitask_pairs(controllers)
    if pairs:
        lines += ["Multi-task's tracking RMSE lower than the baseline's, on the same task and seed:", "",
                  _wins_table(records, pairs, tasks, "tracking_rmse_deg"), ""]
    if "singletask" in controllers and "multitask" in controllers:
        rows = [[_label(c), *(ctx.interval(r.get("ee_force_max") for r in rec.where(records, controller=c, task=t))
                              .text(1) for _, t in tasks)] for c in ("multitask", "singletask")]
        lines += ["Fig. 7 (single-task more aggressive): largest applied end-effector force [N] over the run "
                  "(the paper plots the planned force's norm):", "", rec.markdown_table(header, rows), "",
                  _wins_table(records, [("multitask", "singletask")], tasks, "ee_force_max"), ""]
    friction = [(label, t) for label, t in tasks if t != door.HUMAN_TASK[1]]
    if friction:
        groups = [(label, [(_label(c), [r["tracking_rmse_deg"] for r in rec.where(records, controller=c, task=t)])
                           for c in controllers if rec.where(records, controller=c, task=t)])
                  for label, t in friction]
        ctx.add_figure(_boxplot(ctx.png("tracking_rmse"), groups, "door-angle tracking RMSE [deg]",
                                    "Fig. 5: tracking RMSE per friction task and seed"))
    return lines


def _spring(ctx: Context) -> list[str]:
    from robot_stack.experiments import door_spring

    records = ctx.records
    controllers = _controllers(records, door_spring.CONTROLLERS)
    rate = {c: ctx.interval(r["k_rate_late"] for r in rec.where(records, controller=c)) for c in controllers}
    rows = []
    for c in controllers:
        rs = rec.where(records, controller=c)
        rows.append([_label(c), rate[c].text(),
                     rec.fmt(ratio(rate[c].median, rate["multitask"].median), 3) if "multitask" in rate else "-",
                     rec.fmt(rec.median(r["k_norm_final"] for r in rs), 3),
                     ctx.interval(r["tracking_rmse_deg"] for r in rs).text(2),
                     f"{sum(bool(r.get('fell')) for r in rs)} of {len(rs)}"])
    lines = ["Rate of change of the adapted parameters over the run's last seconds (a settled K has a rate "
             "near 0; the paper's Fig. 8 shows K settling and the offset's bias diverging, no numbers):", "",
             rec.markdown_table(["controller", "\\|dK/dt\\| late [1/s] [95 %] (seeds)", "over multi-task's",
                                 "median \\|K\\| at the end", "tracking RMSE [deg] [95 %]", "fell"], rows), ""]
    if "multitask" in controllers and "offset" in controllers:
        tasks = [(t, t) for t in rec.ordered((r["task"] for r in records), [])]
        lines += ["Multi-task's late \\|dK/dt\\| lower than the offset's, same seed:", "",
                  _wins_table(records, [("multitask", "offset")], tasks, "k_rate_late"), ""]
    return lines


def _sigma_q(ctx: Context) -> list[str]:
    from robot_stack.experiments import ballbot_sigma_q

    best = ballbot_sigma_q.best_sigma_q(ctx.records)
    return ["Lowest mean joint RMSE vs ground truth per model on the training trajectories (the table per "
            f"sigma_q is in `{ctx.name}.md`):", "",
            *(f"- {_label(m)}: sigma_q = {q:g} (mean joint RMSE {v:.4f})" for m, (q, v) in best.items()), ""]


TITLES = {"load-table2": "Table II: load, sinusoidal disturbance",
          "load-table3": "Table III: load, sin + exp disturbance",
          "load-training-seeds": "Tables II and III over training seeds",
          "ballbot-table4": "Table IV and Fig. 4: ballbot",
          "door-friction-human": "Figs. 5-7: door, added friction and human disturbance",
          "door-spring": "Fig. 8: door with a spring",
          "ballbot-sigma-q": "Ballbot sigma_q on training trajectories"}
SECTIONS: dict[str, Callable[[Context], list[str]]] = {
    "load-table2": _table2, "load-table3": _table3, "load-training-seeds": _training_seeds,
    "ballbot-table4": _table4, "door-friction-human": _door, "door-spring": _spring, "ballbot-sigma-q": _sigma_q}


# -- provenance ----------------------------------------------------------------------------
def sweep_lines(md_path: Path) -> dict[str, str]:
    """The provenance lines an experiment's .md ends with: command, date, machine (and commit);
    those it lacks are absent."""
    found: dict[str, str] = {}
    if not md_path.is_file():
        return found
    for line in md_path.read_text(encoding="utf-8").splitlines():
        m = re.match(r"- (command|date|machine|commit): (.*)$", line)
        if m:
            found[m.group(1)] = m.group(2).strip().strip("`") if m.group(1) == "command" else m.group(2).strip()
    return found


def _distinct(values: Iterable[Any]) -> str:
    counts: dict[str, int] = {}
    for v in values:
        counts[str(v)] = counts.get(str(v), 0) + 1
    if not counts:
        return "unknown"
    if len(counts) == 1:
        return f"`{next(iter(counts))}`"
    return ", ".join(f"`{v}` ({n} runs)" for v, n in counts.items())


def provenance(ctx: Context) -> list[str]:
    """Where the section's numbers come from: the records file, the sweep's command, config hash,
    commit, date and machine (records first, the experiment's .md for what records lack)."""
    md = ctx.folder / f"{ctx.name}.md"
    sweep = sweep_lines(md)
    seeds = len({r.get("seed") for r in ctx.records})
    wall_h = sum(float(r.get("wall_s") or 0.0) for r in ctx.records) / 3600.0
    lines = [f"- records: `{ctx.folder / rec.RECORDS_FILE}` ({len(ctx.records)} runs, {seeds} seeds, "
             f"{wall_h:.2f} h of run time)",
             f"- config hash: {_distinct((r.get('settings') or {}).get('config_hash') for r in ctx.records)}",
             f"- commit: {_distinct(r.get('commit') for r in ctx.records)}"]
    if "command" in sweep:
        lines.insert(1, f"- command: `{sweep['command']}`")
    lines += [f"- {k}: {sweep[k]}" for k in ("date", "machine") if k in sweep]
    unknown = [k for k in ("command", "date", "machine") if k not in sweep]
    if unknown:
        lines.append(f"- {', '.join(unknown)}: unknown (not in `{md}`: the sweep writes it when it finishes)")
    return lines


# -- the report ----------------------------------------------------------------------------
def find_records(folder: Path) -> dict[tuple[Path, str], list[dict[str, Any]]]:
    """(results folder, experiment) -> its records, for every <folder>/*/records.jsonl."""
    found: dict[tuple[Path, str], list[dict[str, Any]]] = {}
    for path in sorted(Path(folder).glob(f"*/{rec.RECORDS_FILE}")):
        for r in rec.read_records(path.parent):
            found.setdefault((path.parent, str(r.get("experiment"))), []).append(r)
    return found


def produce_command(name: str, folder: Path) -> str:
    """The command that writes `name`'s records into `folder`."""
    default = DEFAULT_DIR / name
    return f"robot-stack experiment {name}" + ("" if Path(folder) == default else f" --out {folder}")


def write(folder: Path, out: Path | None = None, resamples: int = BOOTSTRAP_RESAMPLES,
          seed: int = BOOTSTRAP_SEED) -> tuple[Path, list[Path]]:
    """Write the report of every experiment under `folder` to `out` (default <folder>/report.md)
    and its PNGs beside it. Returns (report path, PNG paths)."""
    from robot_stack.experiments import EXPERIMENTS

    folder = Path(folder)
    out = Path(out) if out is not None else folder / REPORT_FILE
    out.parent.mkdir(parents=True, exist_ok=True)
    groups = find_records(folder)
    by_name: dict[str, list[dict[str, Any]]] = {}
    for (_, name), rs in groups.items():
        by_name.setdefault(name, []).extend(rs)
    names = [n for n in ORDER if n in EXPERIMENTS] + [n for n in EXPERIMENTS if n not in ORDER]
    lines = [f"# Our results beside the paper's ({folder})", "",
             f"One section per experiment with records under `{folder}`, in the paper's order. Regret: "
             "J(controller) - J(ground truth) of the same task and seed. Intervals: median over the seeds "
             f"[percentile bootstrap {BOOTSTRAP_LEVEL * 100:g} % interval, {resamples} resamples, RNG seed {seed}] "
             "(seed count). Ratios: a controller's median over nominal's (ours and the paper's, '-' where "
             "nominal's is not > 0). Paired: of the seeds of a task that both controllers ran, in how many "
             f"multi-task's figure is lower (lower is better everywhere). The paper's numbers are over {paper.PAPER_SEEDS} noise realisations each.", ""]
    figures: list[Path] = []
    skipped = []
    for name in names:
        mine = [(f, rs) for (f, n), rs in groups.items() if n == name]
        if not mine:
            skipped.append(f"- `{name}`: no records in `{folder / name}`; `{produce_command(name, folder / name)}` "
                           "produces them")
            continue
        for f, rs in mine:
            ctx = Context(name, f, rs, by_name, out.parent, resamples, seed)
            where = "" if f == folder / name else f" in `{f}`"
            lines += [f"## {TITLES.get(name, name)} (`{name}`{where})", "",
                      f"Paper: {paper.CLAIMS[name]}" if name in paper.CLAIMS else "", ""]
            lines += SECTIONS[name](ctx) if name in SECTIONS else []
            lines += [f"![{name}]({p.name})" for p in ctx.figures] + ([""] if ctx.figures else [])
            lines += provenance(ctx) + [""]
            figures += ctx.figures
    unknown = sorted({n for _, n in groups} - set(EXPERIMENTS))
    if skipped or unknown:
        lines += ["## Not in this report", "", *skipped]
        lines += [f"- `{n}`: records of an experiment this report does not know" for n in unknown]
        lines.append("")
    out.write_text("\n".join(lines), encoding="utf-8")
    return out, figures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", nargs="?", default=str(DEFAULT_DIR), metavar="DIR",
                        help="the results folder holding <experiment>/records.jsonl (default docs/results)")
    parser.add_argument("--out", default=None, metavar="FILE", help="the report (default DIR/report.md); PNGs beside it")
    parser.add_argument("--resamples", type=int, default=BOOTSTRAP_RESAMPLES, metavar="N",
                        help=f"bootstrap resamples per interval (default {BOOTSTRAP_RESAMPLES})")
    parser.add_argument("--bootstrap-seed", type=int, default=BOOTSTRAP_SEED, metavar="K",
                        help=f"the bootstrap's RNG seed (default {BOOTSTRAP_SEED})")


def run(args: argparse.Namespace) -> int:
    folder = Path(args.dir)
    if not folder.is_dir():
        print(f"robot-stack report: {folder} is not a folder", file=sys.stderr)
        return 2
    if args.resamples < 1:
        print("robot-stack report: --resamples must be >= 1", file=sys.stderr)
        return 2
    report, figures = write(folder, None if args.out is None else Path(args.out), args.resamples, args.bootstrap_seed)
    print(f"wrote {report}" + "".join(f"\nwrote {f}" for f in figures))
    return 0
