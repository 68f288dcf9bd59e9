"""Node processes start with single-threaded math libraries (launcher.single_threaded_math_env)."""

import os
import subprocess
import sys

from robot_stack.runtime.launcher import MATH_THREAD_VARIABLES, single_threaded_math_env


def test_unset_pool_sizes_become_one_and_a_users_value_is_kept():
    env = single_threaded_math_env({"OMP_NUM_THREADS": "4", "PATH": "/bin"})
    assert env == {k: "1" for k in MATH_THREAD_VARIABLES if k != "OMP_NUM_THREADS"}


def test_numpy_in_such_an_environment_runs_blas_on_one_thread():
    """What the node processes get: after a BLAS call numpy's process has only its own
    thread (OpenBLAS starts one worker per further core otherwise, threads that inherit the
    launcher's CPUs and priority). Linux: threads counted in /proc/self/task."""
    env = {k: v for k, v in os.environ.items() if k not in MATH_THREAD_VARIABLES}
    env.update(single_threaded_math_env(env))
    code = "import numpy, os; a = numpy.ones((300, 300)); a @ a; print(len(os.listdir('/proc/self/task')))"
    probe = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    assert int(probe.stdout.strip()) == 1
