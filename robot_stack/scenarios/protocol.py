"""The scenario protocol: what `robot-stack run` / `collect` and the experiments ask of a robot job.

Every scenario (the B1 + Z1 load and door on the manipulation core, the ballbot) is an object
with this interface; `robot_stack.scenarios.scenario(name)` returns it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from robot_stack.config import Config


@dataclass
class RunOptions:
    """What a closed-loop run is asked to do."""

    controller: str
    mode: str = "lockstep"            # lockstep | realtime
    duration_s: float | None = None   # None: the scenario config's
    seed: int = 0
    task: str | None = None           # None: the scenario's default task
    overrides: list[str] = field(default_factory=list)  # --set KEY=VALUE
    record: str | None = None         # .rrd path
    plots: str | None = None          # folder for PNG plots (None: the scenario's default)
    save_plots: bool = True           # False: no PNGs (sweeps; matplotlib costs ~1-3 s a run)
    quiet: bool = False               # no progress lines (for --json)


@dataclass
class CollectOptions:
    """What `robot-stack collect` asks of a scenario."""

    out_dir: str | None = None        # None: the scenario config's tasks_dir
    tasks: list[str] | None = None    # None: the scenario's training tasks
    seed: int = 0
    overrides: list[str] = field(default_factory=list)
    quiet: bool = False


@dataclass
class RunResult:
    """A run's summary (JSON-able: figures, controller, task, seed, plot files) and its log
    (the scenario's per-tick record, for experiments that need the traces)."""

    summary: dict
    log: Any


class Scenario(Protocol):
    """One robot job: its config, controllers, training data collection and closed-loop runs."""

    name: str
    controllers: tuple[str, ...]
    modes: tuple[str, ...]

    def config(self, overrides: list[str] | tuple[str, ...] = ()) -> Config:
        """configs/scenarios/<name>.toml with `--set` overrides."""

    def default_task(self, cfg: Config) -> str:
        """The plant task a run uses unless told otherwise."""

    def run(self, options: RunOptions) -> RunResult:
        """One closed-loop run."""

    def collect(self, options: CollectOptions) -> list[str]:
        """The training tasks under the nominal controller; the task-data files written."""


def say_function(quiet: bool):
    """print (flushed), or nothing when quiet."""
    return (lambda s: None) if quiet else (lambda s: print(s, flush=True))


def check_run_options(scenario: Scenario, options: RunOptions) -> None:
    """ValueError naming what is wrong with options for this scenario."""
    if options.controller.split("@", 1)[0] not in scenario.controllers:   # "NAME@TASK": a variant of NAME
        raise ValueError(f"unknown controller {options.controller!r} for {scenario.name}; "
                         f"choose one of {', '.join(scenario.controllers)}")
    if options.mode not in scenario.modes:
        raise ValueError(f"{scenario.name} runs in mode {', '.join(scenario.modes)} only (got {options.mode!r})")
    if options.duration_s is not None and not options.duration_s > 0:
        raise ValueError(f"duration must be > 0 s, got {options.duration_s}")
