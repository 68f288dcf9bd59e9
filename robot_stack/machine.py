"""The machine a run or benchmark ran on: printed beside benchmark figures, stored in recordings."""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

REFERENCE_REPEATS = 51


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _reference_work() -> float:
    """A fixed piece of the work a node's tick does: a Python loop and small numpy operations."""
    a = np.broadcast_to(np.eye(3), (4, 3, 3)).copy()
    x = np.ones((4, 3))
    s = 0.0
    for i in range(200):
        s += i * 0.5
    for _ in range(20):
        y = a @ a
        x = x + y[:, 0, :]
        s += float(np.isfinite(x).all())
    return s


def reference_work_us(repeats: int = REFERENCE_REPEATS) -> float:
    """Median wall time [us] of `_reference_work` on the calling thread, now: how fast this
    machine runs node-like Python at this moment (about 0.05 s to measure). Figures from runs
    on machines (or minutes) whose reference times differ are not comparable."""
    _reference_work()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _reference_work()
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times)


def machine_info() -> dict[str, object]:
    """CPU model, core count, memory, OS and Python version, and the reference work time
    (`reference_work_us`, measured now), as a flat dict."""
    mem_gib = None
    try:
        with open("/proc/meminfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("MemTotal"):
                    mem_gib = round(int(line.split()[1]) / 2**20, 1)
                    break
    except OSError:
        pass
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "mem_gib": mem_gib,
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "reference_work_us": round(reference_work_us(), 1),
    }


def machine_line() -> str:
    """One line for the header of a benchmark's table."""
    m = machine_info()
    return (f"machine: {m['cpu']} | {m['cores']} cores (affinity {m['affinity']}) | "
            f"{m['mem_gib']} GiB | {m['os']} | Python {m['python']} | "
            f"reference work {m['reference_work_us']} us (machine speed now; robot_stack.machine)")
