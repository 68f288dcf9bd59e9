import numpy as np
import pytest

from robot_stack.learning import TaskData


def sine_tasks(freqs_amps, n=200, lo=0.0, hi=2.0, noise=0.05, seed=0):
    """Tasks y = sum a sin(2 pi w z) (+ cos) on random z in [lo, hi], in time order."""
    rng = np.random.default_rng(seed)
    tasks = []
    for m, terms in enumerate(freqs_amps):
        z = rng.uniform(lo, hi, size=n)
        y = sum(a * np.sin(2 * np.pi * w * z) + b * np.cos(2 * np.pi * w * z) for w, a, b in terms)
        tasks.append(TaskData(z[:, None], y + noise * rng.normal(size=n), f"task{m}"))
    return tasks


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
