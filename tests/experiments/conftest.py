"""A working directory with a scenario's small committed task data and models (the scenario
fixtures'), so that an experiment's learned controllers find their cached models and train nothing."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

from robot_stack.cli import main

FIXTURES = Path(__file__).resolve().parents[1] / "scenarios" / "fixtures"


def fixture_overrides(scenario: str) -> list[str]:
    """The --set overrides the scenario fixtures trained their models with (FIXTURE_SETS)."""
    path = FIXTURES.parent / "scenario_fixtures.py"
    spec = importlib.util.spec_from_file_location("_experiment_tests_scenario_fixtures", path)
    mod = sys.modules.get(spec.name)
    if mod is None:
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod   # (its dataclasses look their module up there)
        spec.loader.exec_module(mod)
    return list(mod.FIXTURE_SETS[scenario].overrides)


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file below `folder` (relative path -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


class Workdir:
    """A temporary working directory holding one scenario's fixture task data and models."""

    def __init__(self, root: Path, scenario: str) -> None:
        self.root = root
        shutil.copytree(FIXTURES / scenario / "out", root / "out", dirs_exist_ok=True)
        self.overrides = fixture_overrides(scenario)
        self.models = snapshot(root / "out" / "models")

    def sets(self) -> list[str]:
        return [a for o in self.overrides for a in ("--set", o)]

    def experiment(self, capsys, *args: str) -> tuple[int, dict]:
        """`robot-stack experiment ... --json` in this directory: (exit code, the printed JSON or {})."""
        capsys.readouterr()
        code = main(["experiment", *args, *self.sets(), "--json"])
        out = capsys.readouterr().out
        return code, (json.loads(out) if code == 0 else {})

    def trained_nothing(self) -> bool:
        """The models are the fixtures' (none retrained, none added)."""
        return snapshot(self.root / "out" / "models") == self.models


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """workdir(scenario) -> Workdir, with the working directory changed to it."""
    monkeypatch.chdir(tmp_path)
    return lambda scenario: Workdir(tmp_path, scenario)
