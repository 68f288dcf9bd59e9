"""Recorded messages of the B1 + Z1 plant node, to prove a faster plant publishes the same numbers.

`tests/sim_bridge/data/plant_node_reference.npz` holds, per case (task, seed, node rate), the
torque sequence fed to `B1Z1PlantNode` (400 Hz on the 1 kHz physics: 2 or 3 steps a tick; one
case at the physics rate) (a standing joint PD with gravity feedforward,
closed over the node's own readings when recorded; a few ticks without a command and one
with a NaN torque) and every field the node published at each tick, with its `scalars()`.
The test replays the stored torques open loop and compares the messages.

Regenerate (only when a change of the published numbers is intended):

    python tests/sim_bridge/plant_node_reference.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "plant_node_reference.npz"
# (name, task, seed, task overrides, node rate [Hz], ticks)
CASES = (
    ("load", "load_sin_exp", 7, {}, 400.0, 200),
    ("door", "door_human", 3, {"disturbances": [{"type": "door_human_pulses", "rate": 20.0, "duration": [0.02, 0.1],
                                                 "force": [10.0, 40.0], "direction": "both", "shape": "half_sine",
                                                 "lever": 0.75, "start_time": 0.05}]}, 400.0, 200),
    ("stand", "b1_z1_stand", 11, {}, 1000.0, 100),
)
NO_COMMAND = (150, 151, 152)   # ticks without a tau message
NAN_COMMAND = 160              # a tick whose tau holds a NaN


def make_node(task: str, seed: int, overrides: dict, rate_hz: float):
    from robot_stack.config import Config
    from sim_bridge.b1_z1_plant_node import B1Z1PlantNode

    params = Config.from_dict({"task": task, "seed": seed, "task_overrides": overrides})
    return B1Z1PlantNode(params, np.random.default_rng(0), rate_hz)


def tick_time(k: int, rate_hz: float) -> float:
    """The runtime's tick time [s] of tick k (integer nanoseconds, as in robot_stack.runtime)."""
    return (k * round(1e9 / rate_hz)) * 1e-9


def run_node(node, rate_hz: float, torques: np.ndarray | None, ticks: int, control=None) -> dict[str, np.ndarray]:
    """Tick the node `ticks` times (step, then after_publish), the torques given (None: from
    `control(fields)`, recorded); returns the published fields and scalars per tick, and the torques."""
    from robot_stack.runtime.messages import Message
    from robot_stack.schemas.b1_z1 import B1Z1_TAU

    rows: dict[str, list] = {}
    taus = []
    fields = None
    for k in range(ticks):
        t = tick_time(k, rate_hz)
        if torques is not None:
            tau = torques[k]
        elif fields is None or k in NO_COMMAND:
            tau = np.full(19, np.nan)      # (all NaN: no message this tick)
        else:
            tau = control(fields)
            if k == NAN_COMMAND:
                tau = tau.copy()
                tau[4] = np.nan
        taus.append(np.array(tau, dtype=float))
        inputs = {} if np.all(np.isnan(tau)) else {"tau": Message(B1Z1_TAU, k, t, 0.0, {"tau": tau})}
        fields = node.step(t, inputs)["sensors"]
        node.after_publish(t)
        for key, value in fields.items():
            rows.setdefault(key, []).append(np.array(value, dtype=float))
        for key, value in node.scalars().items():
            rows.setdefault("scalar/" + key, []).append(value)
    out = {k: np.array(v) for k, v in rows.items()}
    out["tau"] = np.array(taus)
    return out


def record_case(task: str, seed: int, overrides: dict, rate_hz: float, ticks: int) -> dict[str, np.ndarray]:
    from sim_bridge.plant import Plant
    from sim_bridge.standing_pd import standing_pd

    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conftest import standing_feedforward

    node = make_node(task, seed, overrides, rate_hz)
    ff = standing_feedforward(Plant(task).outputs()["ground_truth"]["q_pin"])
    control = standing_pd(node.plant, ff)
    return run_node(node, rate_hz, None, ticks, control)


def load() -> dict[str, dict[str, np.ndarray]]:
    """{case: {key: per-tick array}} as recorded."""
    out: dict[str, dict[str, np.ndarray]] = {}
    with np.load(DATA) as f:
        for key in f.files:
            case, name = key.split("/", 1)
            out.setdefault(case, {})[name] = f[key]
    return out


def main() -> None:
    arrays = {}
    for name, *case in CASES:
        arrays.update({f"{name}/{k}": v for k, v in record_case(*case).items()})
    DATA.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    print(f"wrote {DATA} ({DATA.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
