"""Executors: who runs a sweep's runs. The experiment logic does not know which one does.

An executor takes the keys to run, `work(key) -> record` (a picklable callable: a module-level
function bound with functools.partial) and `done(key, record)`, which it calls once per finished
run in the calling process (the command appends the record and updates the progress there).

- sequential: one run after the other in this process;
- pool: `workers` processes of this machine (spawned: each imports the stack once);
- ray: Ray tasks, on a local Ray instance bound to 127.0.0.1 with the dashboard off, or on an
  existing cluster (`address`); `pip install -e '.[ray]'`.

An exception in a run (or Ctrl-C) stops the sweep after the runs already done: their records
are in the file, and the same command resumes from there.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from robot_stack.experiments.protocol import RunKey

Work = Callable[[RunKey], dict]
Done = Callable[[RunKey, dict], None]
EXECUTORS = ("local", "ray")


def run_sequential(keys: Sequence[RunKey], work: Work, done: Done) -> None:
    """Run the keys one after the other in this process."""
    for key in keys:
        done(key, work(key))


def run_pool(keys: Sequence[RunKey], work: Work, done: Done, workers: int) -> None:
    """Run the keys on `workers` local processes, `done` as each finishes (in completion order)."""
    if workers <= 1 or len(keys) <= 1:
        run_sequential(keys, work, done)
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(work, key): key for key in keys}
        try:
            remaining = set(futures)
            while remaining:
                finished, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for f in finished:
                    done(futures[f], f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def run_ray(keys: Sequence[RunKey], work: Work, done: Done, workers: int, address: str | None = None) -> None:
    """Run the keys as Ray tasks (one CPU each): on the cluster at `address`, else on a local
    instance with `workers` CPUs bound to 127.0.0.1 and no dashboard, shut down at the end."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("--executor ray needs Ray: pip install -e '.[ray]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, _node_ip_address="127.0.0.1",
                     log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_call)
        pending = {remote.remote(work, key): key for key in keys}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                done(pending.pop(ref), ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()


def _call(work: Work, key: RunKey) -> dict:
    return work(key)


def execute(executor: str, keys: Sequence[RunKey], work: Work, done: Done, workers: int = 1,
            address: str | None = None) -> None:
    """Run `keys` with the named executor ("local": sequential or a process pool; "ray")."""
    if executor == "local":
        run_pool(keys, work, done, workers)
    elif executor == "ray":
        run_ray(keys, work, done, workers, address)
    else:
        raise ValueError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
