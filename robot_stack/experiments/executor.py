"""Executors: who runs a sweep's runs. The experiment logic does not know which one does.

An executor takes the keys to run, `work(key) -> record` (a picklable callable: a module-level
function bound with functools.partial) and `done(record)`, which it calls once per finished run
in the calling process (the command appends the record and prints the progress line there).
Only a sequential one exists; a process pool or Ray would be another function of this shape.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from robot_stack.experiments.protocol import RunKey

Work = Callable[[RunKey], dict]
Done = Callable[[RunKey, dict], None]


def run_sequential(keys: Sequence[RunKey], work: Work, done: Done) -> None:
    """Run the keys one after the other in this process; an exception (or Ctrl-C) stops the
    sweep after the runs already done."""
    for key in keys:
        done(key, work(key))


EXECUTORS: dict[str, Callable[[Sequence[RunKey], Work, Done], None]] = {"sequential": run_sequential}
