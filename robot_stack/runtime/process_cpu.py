"""CPU time of whole processes, every thread included (Zenoh's, the recorder's, the control thread).

Read from /proc/<pid>/task/<tid>/schedstat (its first field: ns on a CPU), so a process set's
CPU over a window is the difference of two samples, whatever its threads do.
"""

from __future__ import annotations

import os
from pathlib import Path


def thread_cpu_ns(pid: int) -> dict[int, int]:
    """ns each live thread of process `pid` has run (empty if the process is gone)."""
    out: dict[int, int] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            out[int(tid)] = int(Path(f"/proc/{pid}/task/{tid}/schedstat").read_text().split()[0])
        except (OSError, ValueError, IndexError):
            continue   # the thread ended between the listing and the read
    return out


def cpu_between(before: dict[int, int], after: dict[int, int]) -> float:
    """CPU seconds the threads ran between two `thread_cpu_ns` samples (threads born in between
    count from 0; threads that ended in between are lost, as /proc no longer lists them)."""
    return sum(ns - before.get(tid, 0) for tid, ns in after.items()) * 1e-9
