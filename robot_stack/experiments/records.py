"""Records and tables of a sweep: the records file, statistics over seeds, markdown, the report.

A results folder holds `records.jsonl`, one JSON object a line, appended (and flushed to disk)
as each run finishes: its key fields, `id` (RunKey.id), `settings` (duration and --set
overrides of the sweep), the figures its experiment's table needs and `wall_s`. A sweep
resumes by skipping the keys already there; a record cut short by an interruption (a last line
without its newline) is ignored, and dropped by the next append. Beside it `<name>.md`: the table of every record, the command
line, the date (UTC), the machine and the commit.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from robot_stack.experiments.protocol import RunKey

RECORDS_FILE = "records.jsonl"


# -- records -------------------------------------------------------------------------------
def new_record(key: RunKey, figures: dict[str, Any], wall_s: float) -> dict[str, Any]:
    """A run's record: the key's fields and id, the figures (JSON-able), the wall time [s]."""
    return {**key.fields(), "id": key.id, **figures, "wall_s": round(float(wall_s), 3)}


def read_records(folder: Path) -> list[dict[str, Any]]:
    """The complete records of <folder>/records.jsonl (none if it does not exist)."""
    path = Path(folder) / RECORDS_FILE
    if not path.is_file():
        return []
    records = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.endswith("\n") and line.strip():
                records.append(json.loads(line))
    return records


def append_record(folder: Path, record: dict[str, Any]) -> None:
    """Append one record to <folder>/records.jsonl, on disk when this returns (a last line cut short
    by an interruption is dropped first)."""
    Path(folder).mkdir(parents=True, exist_ok=True)
    path = Path(folder) / RECORDS_FILE
    with open(path, "a+b") as f:
        if f.seek(0, os.SEEK_END):
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                f.seek(0)
                f.truncate(f.read().rfind(b"\n") + 1)
        f.seek(0, os.SEEK_END)
        f.write((json.dumps(record) + "\n").encode("utf-8"))
        f.flush()
        os.fsync(f.fileno())


def pending(keys: Sequence[RunKey], records: Iterable[dict[str, Any]]) -> list[RunKey]:
    """The keys without a record, in their order."""
    done = {(r.get("experiment"), r.get("id")) for r in records}
    return [k for k in keys if (k.experiment, k.id) not in done]


def rewrite_in_order(folder: Path, keys: Sequence[RunKey]) -> None:
    """Rewrite <folder>/records.jsonl with the records of `keys` in the sweep's order, then any
    others as they were (a parallel sweep appends in completion order; this makes the file the
    same whichever executor ran it). Atomic: a temporary file replaces the old one."""
    path = Path(folder) / RECORDS_FILE
    records = read_records(folder)
    rank = {(k.experiment, k.id): i for i, k in enumerate(keys)}
    ordered_records = sorted(records, key=lambda r: rank.get((r.get("experiment"), r.get("id")), len(rank)))
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in ordered_records), encoding="utf-8")
    os.replace(tmp, path)


def config_hash(config_dict: dict[str, Any]) -> str:
    """A short stable hash of a resolved config (its dict, keys sorted)."""
    import hashlib

    return hashlib.sha256(json.dumps(config_dict, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def other_settings(records: Iterable[dict[str, Any]], settings: dict[str, Any]) -> list[dict[str, Any]]:
    """The distinct settings of records made with settings other than `settings`."""
    seen: list[dict[str, Any]] = []
    for r in records:
        s = r.get("settings")
        if s != settings and s not in seen:
            seen.append(s)
    return seen


def where(records: Iterable[dict[str, Any]], **fields: Any) -> list[dict[str, Any]]:
    """The records whose fields equal `fields`."""
    return [r for r in records if all(r.get(k) == v for k, v in fields.items())]


def ordered(values: Iterable[Any], order: Sequence[Any]) -> list[Any]:
    """The distinct `values`, those in `order` first in its order, the others as they come."""
    distinct = list(dict.fromkeys(values))
    return [v for v in dict.fromkeys(order) if v in distinct] + [v for v in distinct if v not in order]


# -- statistics over seeds -----------------------------------------------------------------
def finite(values: Iterable[Any]) -> np.ndarray:
    """The values that are finite numbers, as an array."""
    out = [float(v) for v in values if v is not None and not isinstance(v, bool) and math.isfinite(float(v))]
    return np.array(out, dtype=float)


def median(values: Iterable[Any]) -> float:
    """Median of the finite values (NaN if none)."""
    v = finite(values)
    return float(np.median(v)) if v.size else math.nan


def quantile(values: Iterable[Any], q: float) -> float:
    """The q-quantile (0..1, linear interpolation) of the finite values (NaN if none)."""
    v = finite(values)
    return float(np.quantile(v, q)) if v.size else math.nan


def value_range(values: Iterable[Any]) -> tuple[float, float]:
    """(min, max) of the finite values ((NaN, NaN) if none)."""
    v = finite(values)
    return (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)


def fmt(value: Any, digits: int = 4) -> str:
    """A number with `digits` decimals, '-' for None or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool):
        return str(value)
    return f"{float(value):.{digits}f}"


def median_range(values: Iterable[Any], digits: int = 2) -> str:
    """'median [min, max]' of the finite values, '-' if none."""
    v = finite(values)
    if not v.size:
        return "-"
    lo, hi = value_range(v)
    return f"{fmt(median(v), digits)} [{fmt(lo, digits)}, {fmt(hi, digits)}]"


# -- markdown ------------------------------------------------------------------------------
def regrets(records: Sequence[dict[str, Any]], task: str, controller: str, reference: str = "ground_truth",
            figure: str = "closed_loop_cost") -> list[float]:
    """figure(controller) - figure(reference) per seed of `task` that both ran (the paper's regret
    with the closed-loop cost)."""
    ref = {r["seed"]: r[figure] for r in where(records, task=task, controller=reference)}
    return [r[figure] - ref[r["seed"]] for r in where(records, task=task, controller=controller) if r["seed"] in ref]


def sweep_caption(records: Sequence[dict[str, Any]], what: str) -> str:
    """`what` with the sweep's seeds, run lengths and how many runs fell, e.g. for a table caption."""
    seeds = len({r["seed"] for r in records})
    durations = sorted({round(r["duration_s"], 2) for r in records})
    fell = sum(bool(r["fell"]) for r in records)
    return (f"{what} ({seeds} seeds, {'/'.join(f'{d:.1f}' for d in durations)} s runs; "
            f"runs that fell: {fell} of {len(records)})")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A markdown table: the header row, the rule, one line per row (cells as str)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


# -- the report ----------------------------------------------------------------------------
def repository_commit(repo: Path | None = None) -> str | None:
    """`git rev-parse HEAD` of the repository holding robot_stack (with ' (uncommitted changes)'
    when the tracked files differ from it), None without git or outside a work tree."""
    repo = repo or Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--"], cwd=repo, capture_output=True, check=False,
                               timeout=30).returncode != 0
    except (OSError, subprocess.SubprocessError):
        return None
    return head + (" (uncommitted changes)" if dirty else "") if head else None


def write_report(path: Path, name: str, summary: str, table: str, command: str, n_records: int,
                 figures: Sequence[Path] = ()) -> Path:
    """Write the experiment's markdown report to `path`: title, summary, table, figures, and the
    provenance lines (command, date UTC, machine, commit). Returns `path`."""
    from robot_stack.machine import machine_line

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    date = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"# {name}", "", summary.strip(), "", table.strip(), ""]
    if figures:
        lines += ["Figures: " + ", ".join(f"`{os.path.relpath(f, path.parent)}`" for f in figures), ""]
    lines += [f"- records: `{RECORDS_FILE}` ({n_records} runs)", f"- command: `{command}`", f"- date: {date}",
              f"- {machine_line()}", f"- commit: {repository_commit() or 'unknown'}", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
