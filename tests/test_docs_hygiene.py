"""Docs hygiene: the project's READMEs, configs and sources read as current facts.

Every tracked Markdown, TOML, Python and JSON5 file is scanned for traces of a lab
diary: a reference to a notes file outside the repository, an issue number, an ISO
date, a time-of-day range, or a path of one particular machine. History belongs in
commit messages; facts the code relies on belong in ``docs/platform-notes.md``.

``docs/results/`` is exempt (the experiment commands write their date and machine line
there on purpose), and so are the recorded scenario fixtures.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

SCANNED_SUFFIXES = (".md", ".toml", ".py", ".json5")

# Folders whose files are not scanned at all.
EXEMPT_PREFIXES = ("docs/results/", "tests/scenarios/fixtures/")

# The patterns are assembled from pieces so that this file does not match itself.
_NOTES_NAME = "FIELD" + "-NOTES"
_MACHINE_ROOT = "/" + "work/"

FORBIDDEN = (
    ("notes file outside the repository", re.compile(re.escape(_NOTES_NAME), re.IGNORECASE)),
    # "issue" or "issues", an optional "#" or "no.", then a number; not "a known issue".
    ("issue number", re.compile(r"\bissues?\s*(?:no\.?\s*)?#?\d+\b", re.IGNORECASE)),
    ("ISO date", re.compile(r"(?<![\w.])20\d\d-[01]\d-[0-3]\d(?!\d)")),
    # HH:MM, a hyphen, an en dash or "to", HH:MM (spaces allowed around the dash).
    (
        "time-of-day range",
        re.compile(r"(?<![\w:.])\d{1,2}:[0-5]\d\s*(?:-|\u2013|to)\s*\d{1,2}:[0-5]\d(?![\w:])"),
    ),
    ("path of one machine", re.compile(re.escape(_MACHINE_ROOT))),
)


def _tracked_files() -> list[str]:
    """Repository-relative paths of the tracked files (a walk when git is unavailable)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"],
            cwd=REPO_ROOT,
            check=True,
            capture_output=True,
        ).stdout
        paths = [p for p in out.decode("utf-8").split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        # hidden folders (.git, .venv, caches), run outputs and build products are not sources
        def is_source(rel: Path) -> bool:
            return not any(
                part.startswith(".") or part in ("out", "build", "__pycache__") or part.endswith(".egg-info")
                for part in rel.parts[:-1]
            )

        paths = [
            rel.as_posix()
            for rel in (p.relative_to(REPO_ROOT) for p in REPO_ROOT.rglob("*") if p.is_file())
            if is_source(rel)
        ]
    return sorted(paths)


def _scanned_files() -> list[str]:
    return [
        p
        for p in _tracked_files()
        if p.endswith(SCANNED_SUFFIXES)
        and not p.startswith(EXEMPT_PREFIXES)
        and (REPO_ROOT / p).is_file()
    ]


def find_violations(paths: list[str]) -> list[str]:
    """``file:line: what: the matched text`` for every forbidden match in ``paths``."""
    found = []
    for rel in paths:
        text = (REPO_ROOT / rel).read_text(encoding="utf-8", errors="replace")
        for lineno, line in enumerate(text.splitlines(), start=1):
            for what, pattern in FORBIDDEN:
                for match in pattern.finditer(line):
                    found.append(f"{rel}:{lineno}: {what}: {match.group(0)!r}")
    return found


def _report(violations: list[str]) -> str:
    return f"{len(violations)} forbidden trace(s):\n" + "\n".join(violations)


def test_patterns_catch_diary_traces_and_spare_ordinary_prose():
    def hits(line: str) -> list[str]:
        return [what for what, pattern in FORBIDDEN if pattern.search(line)]

    assert hits("fixed in issue " + "5") == ["issue number"]
    assert hits("the limit (Issue #" + "7) applies") == ["issue number"]
    assert hits("issues " + "5 and 7") == ["issue number"]
    assert hits("measured on " + "2026" + "-12-18 here") == ["ISO date"]
    assert hits("runs 20:49" + "-20:50, two pairs") == ["time-of-day range"]
    assert hits("at 00:28 \u2013 00:33 UTC") == ["time-of-day range"]
    assert hits("at 9:05 " + "- 9:10") == ["time-of-day range"]
    assert hits("see " + _NOTES_NAME.lower() + ".md") == ["notes file outside the repository"]
    assert hits("run " + _MACHINE_ROOT + "venv/bin/python") == ["path of one machine"]
    for fine in (
        "a known issue with warm starts",
        "issues a warning",
        "x[10:20] = y[0:10]",
        "version 1.10.2, shape (37, 18)",
        "ratio 4:3 of 16:9",
        "see docs/platform-notes.md",
    ):
        assert hits(fine) == [], fine


def test_scan_covers_the_project():
    scanned = _scanned_files()
    assert "README.md" in scanned
    assert any(p.startswith("robot_stack/") and p.endswith(".py") for p in scanned)
    assert any(p.startswith("configs/") and p.endswith(".toml") for p in scanned)
    assert not any(p.startswith(EXEMPT_PREFIXES) for p in scanned)


def test_no_diary_traces_in_the_project():
    violations = find_violations(_scanned_files())
    assert not violations, _report(violations)
