"""Helpers for tests that start the launcher as a subprocess and watch its output."""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs" / "launch" / "demo.toml"


class LauncherProcess:
    """`python -m robot_stack.runtime.launch_command ...` with its stdout read line by line."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "robot_stack.runtime.launch_command", *args],
                                     cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.lines: list[str] = []
        self._q: queue.Queue = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def wait_for(self, text: str, timeout: float) -> str:
        """The first output line containing `text` (AssertionError with the output on timeout)."""
        give_up = time.monotonic() + timeout
        for line in self.lines:
            if text in line:
                return line
        while time.monotonic() < give_up:
            try:
                line = self._q.get(timeout=0.05)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
            if text in line:
                return line
        raise AssertionError(f"no line with {text!r} within {timeout} s; output:\n" + "\n".join(self.lines))

    def ready(self, timeout: float = 60.0) -> dict:
        line = self.wait_for("READY", timeout)
        return json.loads(line.split("READY", 1)[1])

    def finish(self, timeout: float) -> int:
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise
        while True:
            try:
                line = self._q.get(timeout=1.0)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def pid_alive(pid: int) -> bool:
    """True if `pid` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def node_processes() -> list[int]:
    """Pids of every running robot_stack node process on this machine."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    if b"robot_stack.runtime.node_process" in f.read() and pid_alive(int(entry)):
                        pids.append(int(entry))
            except OSError:
                pass
    return pids


def inspect_json(path: Path) -> tuple[int, dict]:
    proc = subprocess.run([sys.executable, "-m", "robot_stack.runtime.inspect_command", str(path), "--json"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    return proc.returncode, json.loads(proc.stdout)
