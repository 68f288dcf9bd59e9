"""Summary statistics of timing samples, the one form every benchmark prints."""

from __future__ import annotations

import numpy as np

_SCALE = {"ns": 1.0, "us": 1e3, "ms": 1e6, "s": 1e9}


def duration_stats(samples_ns, unit: str = "us") -> dict[str, float]:
    """Median, p99, mean and max of durations given in nanoseconds, in `unit` (keys like `median_us`)."""
    if unit not in _SCALE:
        raise ValueError(f"unit must be one of {sorted(_SCALE)}, got {unit!r}")
    a = np.asarray(samples_ns, dtype=float) / _SCALE[unit]
    if a.size == 0:
        raise ValueError("no timing samples")
    return {f"median_{unit}": float(np.median(a)), f"p99_{unit}": float(np.percentile(a, 99)),
            f"mean_{unit}": float(a.mean()), f"max_{unit}": float(a.max())}
