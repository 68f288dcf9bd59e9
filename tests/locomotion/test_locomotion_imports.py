"""robot_stack.locomotion imports only the standard library, numpy, robot_stack.config / machine
and itself (the import contracts cover the project's packages; this covers third-party ones)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import robot_stack.locomotion

ALLOWED = {"numpy", "robot_stack.config", "robot_stack.machine", "robot_stack.locomotion"}


def test_locomotion_imports_only_numpy_and_the_config_layer():
    package = Path(robot_stack.locomotion.__file__).parent
    modules = sorted(package.glob("*.py"))
    assert len(modules) >= 5
    for path in modules:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                allowed = top in sys.stdlib_module_names or any(
                    name == a or name.startswith(a + ".") for a in ALLOWED)
                assert allowed, f"{path.name} imports {name}"
