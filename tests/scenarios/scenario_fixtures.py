"""Recorded closed loops of every scenario and controller: the reference a refactor must keep.

A fixture is a 2 s lockstep run of one (scenario, controller, state source), observed from
outside the scenario code: at every MPC feedback (the RTISolver's `feedback`, whichever
scenario calls it) the harness takes the MPC's initial state x0, its K parameter block, the
plan's first input u0 and status, and the plant's newest ground truth (Pinocchio q, v, the
object's state) with the newest torque command the plant received. With the run's summary
this is what `test_fixtures.py` compares to 1e-9.

The learned controllers use small models trained once on short collections (the `FIXTURE_SETS`
overrides below) and committed with their task data under `fixtures/<scenario>/out/`, so a
fixture run trains nothing: the model cache finds them by their training key.

Regenerate (only in a commit of its own, whose message gives the largest change and why):

    python -m tests.scenarios.scenario_fixtures                      # every fixture
    python -m tests.scenarios.scenario_fixtures ballbot --controllers offset multitask
    python -m tests.scenarios.scenario_fixtures b1_z1_door --retrain  # its small models trained again
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).parent / "fixtures"
DURATION_S = 2.0
SEED = 0


@dataclass(frozen=True)
class FixtureSet:
    """One scenario's fixture runs: its controllers, its two state sources, the task run, and the
    overrides that make its training data and models small (applied to training and runs alike)."""

    scenario: str
    controllers: tuple[str, ...]
    state_sources: tuple[str, str]
    task: str
    overrides: tuple[str, ...]


FIXTURE_SETS: dict[str, FixtureSet] = {
    "b1_z1_load": FixtureSet(
        "b1_z1_load", ("nominal", "ground_truth", "offset", "singletask", "multitask", "nn"),
        ("ground_truth", "estimator"), "load_sin_w2",
        ("collect.duration_s=3.0", "training.nn_iter=100")),
    "b1_z1_door": FixtureSet(
        "b1_z1_door", ("nominal", "ground_truth", "offset", "singletask", "multitask", "nn"),
        ("ground_truth", "estimator"), "door_friction_2p5kg",
        ("collect.duration_s=3.0", "training.nn_iter=100")),
    "ballbot": FixtureSet(
        "ballbot", ("nominal", "ground_truth", "offset", "singletask", "multitask"),
        ("ground_truth", "sensors"), "ballbot_perturbed",
        ("trajectories.duration_s=1.5",)),
}

# summary keys that are timings (wall clock) or paths: not compared
TIMING_KEYS = ("rti_ms_median", "rti_ms_p99", "plots", "wall_s", "rti_ms")


def fixture_cases() -> list[tuple[str, str, str]]:
    """Every (scenario, controller, state source)."""
    return [(s.scenario, c, src) for s in FIXTURE_SETS.values() for c in s.controllers for src in s.state_sources]


def case_name(scenario: str, controller: str, state_source: str) -> str:
    return f"{scenario}__{controller}__{state_source}"


class _Observer:
    """Wraps Plant.step and RTISolver.feedback (calling through unchanged) and logs per feedback."""

    def __init__(self) -> None:
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "x0", "K", "u0", "q", "v", "object_q",
                                                                  "object_v", "tau")}
        self.statuses: list[str] = []
        self._truth: dict | None = None
        self._tau: np.ndarray | None = None

    @contextlib.contextmanager
    def attached(self):
        from robot_stack.mpc.rti_solver import RTISolver
        from sim_bridge.plant import Plant

        plant_step, feedback = Plant.step, RTISolver.feedback
        observer = self

        def step(plant, t, inputs=None):
            out = plant_step(plant, t, inputs)
            if inputs and "tau" in inputs:
                observer._tau = np.array(inputs["tau"], float)
            observer._truth = out["ground_truth"]
            return out

        def observed_feedback(solver, x0):
            plan = feedback(solver, x0)
            observer.record(solver, x0, plan)
            return plan

        Plant.step, RTISolver.feedback = step, observed_feedback
        try:
            yield self
        finally:
            Plant.step, RTISolver.feedback = plant_step, feedback

    def record(self, solver, x0, plan) -> None:
        gt = self._truth or {}
        r = self.rows
        r["t"].append(np.array([float(gt.get("stamp", np.nan))]))
        r["x0"].append(np.array(x0, float).reshape(-1))
        has_k = any(b.name == "K" for b in solver.ocp.parameter_blocks)
        r["K"].append(solver.get_parameter("K")[0] if has_k else np.zeros(0))
        r["u0"].append(np.array(plan.u[0], float))
        for key in ("q", "v"):
            r[key].append(np.array(gt.get(f"{key}_pin", np.zeros(0)), float))
        for key in ("object_q", "object_v"):
            r[key].append(np.array(gt.get(key, np.zeros(0)), float).reshape(-1))
        r["tau"].append(np.zeros(0) if self._tau is None else self._tau.copy())
        self.statuses.append(plan.status)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for k, rows in self.rows.items():
            width = max((x.size for x in rows), default=0)
            # the first rows may lack a torque (before the first WBC tick): NaN-padded
            out[k] = np.array([np.pad(x, (0, width - x.size), constant_values=np.nan) for x in rows])
        out["status"] = np.array(self.statuses)
        return out


def _copy_training_data(scenario: str, root: Path) -> None:
    src = FIXTURES / scenario / "out"
    if src.is_dir():
        shutil.copytree(src, root / "out", dirs_exist_ok=True)


def run_case(scenario_name: str, controller: str, state_source: str, root: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(summary, per-feedback arrays) of one fixture run with its working directory at `root`
    (the committed task data and models copied there first)."""
    from robot_stack.scenarios import RunOptions, scenario

    fs = FIXTURE_SETS[scenario_name]
    root.mkdir(parents=True, exist_ok=True)
    _copy_training_data(scenario_name, root)
    overrides = list(fs.overrides) + [f"closed_loop.state_source={json.dumps(state_source)}"]
    cwd = os.getcwd()
    os.chdir(root)
    try:
        with _Observer().attached() as obs:
            summary = scenario(scenario_name).run(RunOptions(
                controller=controller, duration_s=DURATION_S, seed=SEED, task=fs.task, overrides=overrides,
                plots=str(root / "plots"), quiet=True)).summary
    finally:
        os.chdir(cwd)
    return summary, obs.arrays()


def comparable_summary(summary: dict) -> dict:
    """The summary without timings and paths."""
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


def fixture_paths(scenario: str, controller: str, state_source: str) -> tuple[Path, Path]:
    name = case_name(scenario, controller, state_source)
    return FIXTURES / scenario / f"{name}.npz", FIXTURES / scenario / f"{name}.json"


def write_fixtures(scenarios: list[str], controllers: list[str] | None = None, retrain: bool = False) -> None:
    """Write the cases of `scenarios` (only `controllers` if given), each run from a fresh copy of
    the committed task data and models, as the test runs it. With `retrain` (or when a scenario has
    none committed) the small models are trained first: the first run of each learned controller
    collects and trains in a working root whose out/tasks and out/models are kept under fixtures/."""
    import tempfile

    for scenario in scenarios:
        fs = FIXTURE_SETS[scenario]
        keep = FIXTURES / scenario / "out"
        with tempfile.TemporaryDirectory(prefix=f"fixture_{scenario}_") as tmp:
            if retrain or not keep.is_dir():
                shutil.rmtree(keep, ignore_errors=True)
                train_root = Path(tmp) / "train"
                for controller in fs.controllers:
                    if controller not in ("nominal", "ground_truth"):
                        print(f"fixture: training {scenario} {controller}", flush=True)
                        run_case(scenario, controller, fs.state_sources[0], train_root)
                for sub in ("tasks", "models"):
                    if (train_root / "out" / sub).is_dir():
                        shutil.copytree(train_root / "out" / sub, keep / sub)
            for controller in (controllers or fs.controllers):
                for source in fs.state_sources:
                    print(f"fixture: {scenario} {controller} {source}", flush=True)
                    summary, arrays = run_case(scenario, controller, source, Path(tmp) / case_name(
                        scenario, controller, source))
                    npz, js = fixture_paths(scenario, controller, source)
                    np.savez_compressed(npz, **arrays)
                    js.write_text(json.dumps(comparable_summary(summary), indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="regenerate the scenario fixtures (see the module docstring)")
    parser.add_argument("scenarios", nargs="*", default=list(FIXTURE_SETS))
    parser.add_argument("--controllers", nargs="+", default=None, help="only these controllers' cases")
    parser.add_argument("--retrain", action="store_true", help="train the small models again first")
    a = parser.parse_args()
    write_fixtures(a.scenarios, a.controllers, a.retrain)
