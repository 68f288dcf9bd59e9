"""What an experiment is: its options, the key of one run, and the module interface.

An experiment module has

    NAME: str                      the verb's name, e.g. "load-table2"
    __doc__                        what it measures (the first line is its one-line summary)
    DEFAULT_SEEDS: int             seeds when --seeds is not given
    DEFAULT_DURATION_S: float | None   s per run when --duration is not given (None: the scenario config's)
    runs(options) -> list[RunKey]  the sweep, in the order it runs (ValueError on a bad option)
    run_one(key, options) -> dict  one record: the key's fields, the figures its table needs, wall time
    table(records) -> str          markdown of every record in the results folder
    figures(records, options) -> list[Path]   optional: PNGs drawn from the records

and is registered in robot_stack/experiments/__init__.py. It knows nothing of how its runs are
executed (executor.py) or where records are stored (records.py).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol


@dataclass(frozen=True)
class ExperimentOptions:
    """The options of one sweep, resolved by the command (seeds and duration have their defaults)."""

    seeds: int = 1
    first_seed: int = 0
    duration_s: float | None = None      # None: the scenario config's run length
    overrides: tuple[str, ...] = ()      # scenario config --set KEY=VALUE, applied to every run
    controllers: tuple[str, ...] | None = None   # None: the experiment's own set
    tasks: tuple[str, ...] | None = None         # None: the experiment's own set
    out: Path = Path(".")                # the results folder (records, report, figures, traces)
    config_hash: str = ""                # of the resolved scenario config (file + overrides) every run uses

    @property
    def seed_range(self) -> range:
        """The noise seeds of the sweep: first_seed .. first_seed + seeds - 1."""
        return range(self.first_seed, self.first_seed + self.seeds)

    def settings(self) -> dict[str, Any]:
        """What every run of the sweep shares beyond its key (stored with each record)."""
        return {"duration_s": self.duration_s, "overrides": list(self.overrides), "config_hash": self.config_hash}


@dataclass(frozen=True)
class RunKey:
    """One run of a sweep: experiment x controller x task x seed, plus the experiment's own fields
    (e.g. sigma_q); JSON-able values only."""

    experiment: str
    controller: str
    task: str
    seed: int
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        """A unique, stable, file-name-safe text of the key (without the experiment)."""
        parts = [self.controller, self.task, f"seed{self.seed}"]
        parts += [f"{k}={json.dumps(self.extra[k])}" for k in sorted(self.extra)]
        return "__".join(p.replace("/", "_").replace(" ", "") for p in parts)

    def fields(self) -> dict[str, Any]:
        """The key as record fields."""
        return {"experiment": self.experiment, "controller": self.controller, "task": self.task,
                "seed": self.seed, **self.extra}


class Experiment(Protocol):
    """The module interface above (for type checkers)."""

    NAME: str
    DEFAULT_SEEDS: int
    DEFAULT_DURATION_S: float | None

    def runs(self, options: ExperimentOptions) -> list[RunKey]: ...

    def run_one(self, key: RunKey, options: ExperimentOptions) -> dict: ...

    def table(self, records: Sequence[dict]) -> str: ...


def chosen(asked: Sequence[str] | None, known: Sequence[str], what: str,
           default: Sequence[str] | None = None) -> list[str]:
    """`asked` (in the order of `known`), or `default` (all of `known` if None) when nothing was
    asked; ValueError naming the unknown ones and the choices."""
    if asked is None:
        return list(known if default is None else default)
    unknown = [a for a in asked if a not in known]
    if unknown:
        raise ValueError(f"unknown {what} {', '.join(map(repr, unknown))}; choose from {', '.join(known)}")
    return [k for k in known if k in asked]


def with_reference(reference: str, asked: Sequence[str] | None, known: Sequence[str]) -> list[str]:
    """The reference controller (always run: the others are measured against it), then the chosen
    ones of `known` (`asked` may name the reference too)."""
    others = None if asked is None else [a for a in asked if a != reference]
    return [reference, *chosen(others, known, "controller")]
