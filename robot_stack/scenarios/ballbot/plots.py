"""PNG plots of one ballbot run (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_run(logs: dict, folder: Path, stem: str) -> list[str]:
    """End-effector error [m] and base tilt [deg] over time; returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    a.plot(logs["t"], np.linalg.norm(logs["ee"] - logs["target"], axis=1))
    a.set_ylabel("EE error [m]")
    b.plot(logs["t"], logs["tilt_deg"])
    b.set_ylabel("tilt [deg]")
    b.set_xlabel("t [s]")
    path = folder / f"{stem}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [str(path)]
