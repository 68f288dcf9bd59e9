"""A node process whose launcher dies is killed, even when it is stopped (SIGSTOP): a stopped
process does not act on SIGTERM, and a frozen node left behind would hold its CPU's place
in later runs."""

from __future__ import annotations

import subprocess
import sys
import time

from tests.runtime.process_set import pid_alive

GRANDCHILD = (
    "import os, signal, time\n"
    "from robot_stack.runtime.node_process import _die_with_parent\n"
    "_die_with_parent(os.getppid())\n"
    "print(os.getpid(), flush=True)\n"
    "os.kill(os.getpid(), signal.SIGSTOP)\n"
    "time.sleep(60)\n")

PARENT = (
    "import subprocess, sys\n"
    f"p = subprocess.Popen([sys.executable, '-c', {GRANDCHILD!r}], stdout=subprocess.PIPE, text=True)\n"
    "print(p.stdout.readline().strip(), flush=True)\n"
    "import time; time.sleep(0.3)\n")   # the grandchild is stopped by now; then this parent exits


def _state(pid: int) -> str:
    with open(f"/proc/{pid}/stat", encoding="utf-8") as f:
        return f.read().rsplit(")", 1)[1].split()[0]


def test_a_stopped_node_dies_with_its_launcher():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    pid = int(parent.stdout.readline())
    deadline = time.monotonic() + 5.0
    while pid_alive(pid) and _state(pid) != "T" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert parent.wait(timeout=10) == 0
    deadline = time.monotonic() + 5.0
    while pid_alive(pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    alive = pid_alive(pid)
    if alive:   # do not leave it behind whatever the outcome
        import os
        import signal
        os.kill(pid, signal.SIGKILL)
    assert not alive, "the stopped grandchild outlived its parent"
