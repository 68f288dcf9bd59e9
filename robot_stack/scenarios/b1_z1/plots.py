"""PNG plots of a B1 + Z1 manipulation run: the object against its reference, K, the error."""

from __future__ import annotations

import os

from robot_stack.scenarios.b1_z1.loop_log import LoopLog
from robot_stack.scenarios.b1_z1.object_model import ManipulatedObject


def save_plots(obj: ManipulatedObject, log: LoopLog, folder: str, title: str) -> list[str]:
    """The object's tracking (its own plot), K over time, measured vs predicted error; the files."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    files = []

    def save(fig, ax, stem: str) -> None:
        ax.set_xlabel("t [s]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
        files.append(os.path.join(folder, f"{stem}.png"))
        fig.tight_layout(), fig.savefig(files[-1], dpi=120), plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    stem = obj.plot_tracking(ax, log)
    ax.set_title(title)
    save(fig, ax, stem)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(log.t_s, log.k)
    ax.set_ylabel("K"), ax.set_title(f"{title}: error-model coefficients")
    save(fig, ax, "k")
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(log.t_s, log.y, ".", ms=2, label="measured y = a_hat - f_n")
    ax.plot(log.t_s, log.e_pred, label="model e(z; K)")
    ax.set_ylabel(f"error [{', '.join(obj.output_names)}]"), ax.set_title(f"{title}: error")
    save(fig, ax, "error")
    return files
