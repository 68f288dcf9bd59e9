"""Waiting for a deadline on the wall clock, and the process's CPU affinity and scheduling policy."""

from __future__ import annotations

import os
import time


def sleep_until(deadline: float, spin_s: float) -> None:
    """Sleep until `spin_s` before `deadline` (time.monotonic seconds), then busy-wait to it."""
    remaining = deadline - time.monotonic() - spin_s
    if remaining > 0:
        time.sleep(remaining)
    while time.monotonic() < deadline:
        pass


def set_affinity(cpus: tuple[int, ...]) -> str | None:
    """Pin this thread (and threads it starts later) to `cpus`; no-op for an empty tuple.

    CPUs this process may not use (a container's cpuset) are dropped; if none is left the
    thread stays unpinned. Returns a warning in those cases.
    """
    if not cpus:
        return None
    if not hasattr(os, "sched_setaffinity"):
        return "CPU affinity is not supported on this OS; running unpinned"
    allowed = os.sched_getaffinity(0)
    usable = set(cpus) & allowed
    if not usable:
        return f"CPUs {sorted(cpus)} are not available (allowed: {sorted(allowed)}); running unpinned"
    os.sched_setaffinity(0, usable)
    if usable != set(cpus):
        return f"CPUs {sorted(set(cpus) - usable)} are not available; pinned to {sorted(usable)}"
    return None


def set_realtime_policy(policy: str, priority: int) -> str | None:
    """SCHED_FIFO at `priority` for this thread if `policy` is 'fifo'; returns a warning if not permitted."""
    if policy != "fifo":
        return None
    if not hasattr(os, "SCHED_FIFO"):
        return "SCHED_FIFO is not supported on this OS; running with the normal policy"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return f"SCHED_FIFO not permitted ({exc}); running with the normal policy"
    return None


def set_normal_policy() -> None:
    """Back to SCHED_OTHER for this thread (no-op if that fails)."""
    if not hasattr(os, "SCHED_OTHER"):
        return
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, OSError):
        pass
