"""`robot-stack bench jitter`: how late this machine wakes a periodic real-time loop, per core.

A deadline miss in a process set is the node's own cost plus what the machine adds: the
wake-up of a sleeping thread, a hypervisor that deschedules the virtual CPU, interrupts. This
benchmark measures the second part alone, so a real-time report can be read against it: on
each CPU in turn, one process (SCHED_FIFO where permitted) ticks at `--rate`, sleeps to each
deadline like a runtime node (`realtime_clock.sleep_until`, the launch config's spin), does
`--work-us` of busy work and records how late each tick started. Run it with nothing else on
the machine; run it before and after a real-time measurement to know the minute's noise.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rate", type=float, default=1000.0, help="tick rate in Hz (default 1000, the plant's)")
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per CPU (default 5)")
    parser.add_argument("--cpus", type=int, nargs="*", default=None, help="CPUs to measure (default: all allowed)")
    parser.add_argument("--work-us", type=float, default=100.0, help="busy work per tick in us (default 100)")
    parser.add_argument("--spin-us", type=float, default=50.0,
                        help="busy-wait before each deadline in us (default 50, the launch configs' spin_s)")
    parser.add_argument("--late-ms", type=float, default=0.5, help="a tick this late counts as late (default 0.5)")
    parser.add_argument("--policy", choices=("fifo", "other"), default="fifo",
                        help="scheduling policy of the loop (SCHED_FIFO where permitted)")
    parser.add_argument("--priority", type=int, default=60, help="SCHED_FIFO priority (default 60)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def tick_lateness(rate_hz: float, duration_s: float, work_s: float, spin_s: float) -> np.ndarray:
    """Lateness [s] of each tick of a loop at rate_hz for duration_s on the calling thread."""
    from robot_stack.runtime.realtime_clock import sleep_until

    if not rate_hz > 0 or not duration_s > 0 or work_s < 0 or spin_s < 0:
        raise ValueError("rate and duration must be > 0, work and spin >= 0")
    period = 1.0 / rate_hz
    n = int(duration_s * rate_hz)
    late = np.empty(n)
    t0 = time.monotonic() + period
    for k in range(n):
        deadline = t0 + k * period
        sleep_until(deadline, spin_s)
        late[k] = time.monotonic() - deadline
        end = time.monotonic() + work_s
        while time.monotonic() < end:
            pass
    return late


def lateness_summary(late_s: np.ndarray, late_ms: float) -> dict[str, float]:
    """p50 / p99 / max lateness [ms] and the percentage of ticks later than late_ms."""
    ms = np.asarray(late_s, float) * 1e3
    if ms.size == 0:
        raise ValueError("no ticks")
    return {"ticks": int(ms.size), "p50_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max()), "late_percent": float(100.0 * np.mean(ms > late_ms))}


def _on_cpu(cpu: int, args: argparse.Namespace) -> dict:
    """Measure in a child process pinned to `cpu` (the parent's policy and affinity stay as they were)."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)

    def work() -> None:
        from robot_stack.runtime.realtime_clock import set_affinity, set_realtime_policy

        warnings = [w for w in (set_affinity((cpu,)),
                                set_realtime_policy(args.policy, args.priority)) if w]
        late = tick_lateness(args.rate, args.duration, args.work_us * 1e-6, args.spin_us * 1e-6)
        child.send({"cpu": cpu, **lateness_summary(late, args.late_ms), "warnings": warnings})

    p = ctx.Process(target=work, daemon=True)
    p.start()
    timeout = args.duration * 3 + 10.0
    if not parent.poll(timeout):
        p.kill()
        raise RuntimeError(f"jitter loop on CPU {cpu} did not finish within {timeout:.0f} s")
    out = parent.recv()
    p.join(5.0)
    return out


def run(args: argparse.Namespace) -> int:
    from robot_stack.machine import machine_line

    allowed = sorted(os.sched_getaffinity(0))
    cpus = allowed if not args.cpus else args.cpus
    bad = [c for c in cpus if c not in allowed]
    if bad:
        raise SystemExit(f"CPUs {bad} are not available to this process (allowed: {allowed})")
    if not args.rate > 0 or not args.duration > 0 or args.work_us * 1e-6 >= 1.0 / args.rate:
        raise SystemExit("--rate and --duration must be > 0 and --work-us below the period")
    rows = []
    for cpu in cpus:
        if not args.json:
            print(f"  CPU {cpu}: {args.duration:.0f} s at {args.rate:.0f} Hz ...", flush=True)
        rows.append(_on_cpu(cpu, args))
    out = {"benchmark": "jitter", "rate_hz": args.rate, "duration_s": args.duration, "work_us": args.work_us,
           "spin_us": args.spin_us, "late_ms": args.late_ms, "policy": args.policy, "cpus": rows,
           "machine": machine_line()}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"bench jitter: wake-up lateness of a {args.rate:.0f} Hz loop ({args.work_us:.0f} us work, "
          f"{args.spin_us:.0f} us spin, policy {args.policy}), {args.duration:.0f} s per CPU")
    print(out["machine"])
    print(f"{'cpu':>4} {'ticks':>7} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'> ' + str(args.late_ms) + ' ms':>10}")
    for r in rows:
        print(f"{r['cpu']:>4} {r['ticks']:>7} {r['p50_ms']:>8.3f} {r['p99_ms']:>8.3f} {r['max_ms']:>8.2f} "
              f"{r['late_percent']:>9.2f}%")
        for w in r["warnings"]:
            print(f"     warning: {w}")
    return 0
