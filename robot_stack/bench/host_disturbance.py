"""A reproducible host disturbance for real-time benchmarks (configs/bench/host_disturbance.toml).

A separate process at SCHED_FIFO above every node takes the CPUs in turn: `burst_ms` of busy
work every `burst_period_ms`, each burst on the next CPU, and every `stall_period_s` one stall
of `stall_ms`. It runs for a given duration and dies with its parent (PR_SET_PDEATHSIG), so a
benchmark cannot leave it behind.

    python -m robot_stack.bench.host_disturbance CONFIG DURATION_S   # what `bench realtime --disturb` starts
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from robot_stack.config import Config, read_settings, repo_configs_dir, setting

DEFAULT_CONFIG = repo_configs_dir() / "bench" / "host_disturbance.toml"


@dataclass(frozen=True, kw_only=True)
class DisturbancePattern:
    """The disturbance's pattern (see the config file for the meaning of each key)."""

    priority: int = setting(min=1, max=99)
    burst_ms: float = setting(min=0.0)
    burst_period_ms: float = setting(positive=True)
    stall_ms: float = setting(min=0.0)
    stall_period_s: float = setting(positive=True)
    cpus: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.burst_ms >= self.burst_period_ms:
            raise ValueError(f"burst_ms ({self.burst_ms}) must be below burst_period_ms ({self.burst_period_ms})")

    @classmethod
    def load(cls, path: str | Path = DEFAULT_CONFIG) -> "DisturbancePattern":
        return read_settings(cls, Config.load(path))

    def describe(self) -> str:
        cpus = ",".join(map(str, self.cpus)) or "all"
        return (f"SCHED_FIFO {self.priority}: {self.burst_ms:g} ms every {self.burst_period_ms:g} ms on CPUs "
                f"{cpus} in turn, a {self.stall_ms:g} ms stall every {self.stall_period_s:g} s")

    def to_dict(self) -> dict:
        return asdict(self)


def _spin(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def disturb(pattern: DisturbancePattern, duration_s: float) -> int:
    """Run the pattern on this process for duration_s seconds; the number of bursts done."""
    cpus = list(pattern.cpus) or sorted(os.sched_getaffinity(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(pattern.priority))
    except (PermissionError, OSError) as exc:
        print(f"host disturbance: SCHED_FIFO {pattern.priority} not permitted ({exc}); running at normal priority",
              file=sys.stderr, flush=True)
    t0 = time.monotonic()
    period = pattern.burst_period_ms * 1e-3
    next_stall = t0 + pattern.stall_period_s
    k = 0
    while True:
        deadline = t0 + k * period
        now = time.monotonic()
        if now - t0 >= duration_s:
            return k
        if deadline > now:
            time.sleep(deadline - now)
        os.sched_setaffinity(0, {cpus[k % len(cpus)]})
        if time.monotonic() >= next_stall:
            _spin(pattern.stall_ms * 1e-3)
            next_stall += pattern.stall_period_s
        else:
            _spin(pattern.burst_ms * 1e-3)
        k += 1


def start(pattern_path: str | Path, duration_s: float) -> subprocess.Popen:
    """The disturbance as a child process for duration_s seconds (it dies with this process)."""
    return subprocess.Popen([sys.executable, "-m", "robot_stack.bench.host_disturbance", str(pattern_path),
                             str(duration_s)], stdin=subprocess.DEVNULL)


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m robot_stack.bench.host_disturbance CONFIG DURATION_S", file=sys.stderr)
        return 2
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG: end with the benchmark that started us
    disturb(DisturbancePattern.load(argv[0]), float(argv[1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
