"""Reference QP data of the whole-body controller: per tick its inputs and the QP it built.

A short B1 + Z1 closed loop in MuJoCo (task b1_z1_stand, ground-truth state, self-collision
rows on): the arm first folds toward the trunk (so self-collision rows are active), then
three recorded segments of consecutive ticks, each on a new controller (no warm start, no
collision-query history from before the segment; a test replays a segment on a new one):

- "hold":  base pose reference off the state (1 cm up, 0.03 rad yaw), base velocity and
           acceleration feedforward, arm references with rates, leg_q given, an object force;
- "ee":    a tool-point target (some ticks with its velocity and acceleration, some without),
           leg_q None;
- "swing": the RL foot out of stance (its force zero, the others share the weight).

Stored per tick (data/qp_reference.npz, compressed): t, segment, q, v, every
WholeBodyPlan field (optional ones with a has_<name> flag), and the controller's
outputs: H, g, A, b, C, l, u, x, tau (the returned torques), qp_iterations.

Regenerate (overwrites the file; the reference is meant to stay what the code produced
when it was recorded):

    python -m tests.wbc.record_qp_data [--out PATH]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

DATA_PATH = Path(__file__).parent / "data" / "qp_reference.npz"
SEGMENTS = ("hold", "ee", "swing")
TICKS_PER_SEGMENT = 10
FOLD_S = 0.6              # s of arm folding before the first segment
GAP_TICKS = 20            # ticks between segments (the loop goes on with the previous plan)
ARM_FOLD_RAD = np.array([0.0, 1.6, -0.3, 0.0, 0.2, 0.0])
PLAN_ARRAYS = ("base_pos_world", "base_quat_xyzw", "base_vel_world", "base_acc_world", "arm_q", "arm_v",
               "arm_acc", "contact_forces_world", "ee_force_on_robot_world", "stance")
PLAN_OPTIONAL = ("leg_q", "ee_pos_world", "ee_vel_world", "ee_acc_world")
PLAN_OPTIONAL_SHAPES = {"leg_q": (12,), "ee_pos_world": (3,), "ee_vel_world": (3,), "ee_acc_world": (3,)}
OUTPUTS = ("H", "g", "A", "b", "C", "l", "u", "x")


def _plan(ctrl, segment: str, k: int, t: float, q0: np.ndarray, ee0: np.ndarray):
    """The plan of tick k (0.. over the whole run) in `segment` ("fold" before the first)."""
    import pinocchio as pin

    arm = ctrl.arm_task.q_indices
    ramp = min(t / FOLD_S, 1.0)
    p = ctrl.hold_plan(t, q0)
    p.arm_q = q0[arm] + ARM_FOLD_RAD * ramp
    if segment == "fold":
        return p
    s = 0.01 * k
    p.base_pos_world = p.base_pos_world + np.array([0.0, 0.0, 0.01])
    p.base_quat_xyzw = pin.Quaternion(pin.Quaternion(p.base_quat_xyzw).toRotationMatrix()
                                      @ pin.rpy.rpyToMatrix(0.01, -0.02, 0.03)).coeffs()
    p.base_vel_world = np.array([0.01, -0.02, 0.005, 0.02, -0.01, 0.03]) * np.cos(s)
    p.base_acc_world = np.array([0.1, 0.05, -0.2, 0.3, -0.1, 0.2]) * np.sin(s)
    p.arm_v = np.array([0.1, -0.2, 0.1, 0.05, -0.05, 0.1]) * np.cos(s)
    p.arm_acc = np.array([0.5, 0.2, -0.3, 0.1, 0.0, -0.2]) * np.sin(s)
    p.gripper_q = -0.1
    p.ee_force_on_robot_world = np.array([1.0, -2.0, -15.0])
    if segment == "ee":
        p.leg_q = None
        p.ee_pos_world = ee0 + np.array([0.03, -0.02, 0.04])
        if k % 2 == 0:
            p.ee_vel_world = np.array([0.05, 0.0, -0.02])
            p.ee_acc_world = np.array([0.0, 0.3, 0.1])
    elif segment == "swing":
        stance = np.array([True, True, True, False])
        p.stance = stance
        forces = np.zeros((4, 3))
        forces[stance, 2] = ctrl.total_mass * ctrl.gravity / 3.0
        forces[0, 0:2] = [2.0, -1.0]
        p.contact_forces_world = forces
    return p


def record(out: Path = DATA_PATH) -> dict[str, np.ndarray]:
    """Run the loop and write the reference to `out`; returns the stored arrays."""
    from robot_stack.wbc import WholeBodyController

    from .conftest import WBC_RATE_HZ, ClosedLoop

    ctrl = WholeBodyController.from_config_file()
    if not ctrl.self_collision_enabled:
        raise RuntimeError("the reference needs the self-collision rows (configs/wbc/b1_z1.toml)")
    loop = ClosedLoop(ctrl)
    ctrl.cfg_pin.update(loop.q0, np.zeros(ctrl.model.nv))
    ee0 = ctrl.cfg_pin.pos_point_world[ctrl.ee_frame].copy()
    rows: dict[str, list] = {}
    state = {"k": 0, "segment": "fold", "keep": False, "plan": None}

    def plan_fn(t, q0):
        state["plan"] = _plan(loop.ctrl, state["segment"], state["k"], t, q0, ee0)
        return state["plan"]

    def on_tick(t, q, v, tau, c):
        state["k"] += 1
        if not state["keep"]:
            return
        if c.status.mode != "qp":
            raise RuntimeError(f"tick at t={t}: {c.status}")
        p = state["plan"]
        row = {"t": t, "segment": SEGMENTS.index(state["segment"]), "q": q.copy(), "v": v.copy(),
               "stamp": p.stamp, "gripper_q": p.gripper_q, "tau": tau.copy(),
               "qp_iterations": c.status.qp_iterations}
        for name in PLAN_ARRAYS:
            row[name] = np.array(getattr(p, name))
        for name in PLAN_OPTIONAL:
            value = getattr(p, name)
            row[f"has_{name}"] = value is not None
            row[name] = np.zeros(PLAN_OPTIONAL_SHAPES[name]) if value is None else np.array(value)
        for name in OUTPUTS:
            row[name] = np.array(getattr(c.qp, name))
        for key, value in row.items():
            rows.setdefault(key, []).append(value)

    period = 1.0 / WBC_RATE_HZ
    loop.run(FOLD_S, plan_fn, on_tick=on_tick)
    for seg in SEGMENTS:
        # each segment starts on a new controller (no warm start, no collision-query history):
        # what a test replaying the segment on a new controller computes
        loop.ctrl = WholeBodyController.from_config_file()
        state["segment"], state["keep"] = seg, True
        loop.run(TICKS_PER_SEGMENT * period, plan_fn, on_tick=on_tick)
        state["keep"] = False
        loop.run(GAP_TICKS * period, plan_fn, on_tick=on_tick)
    data = {key: np.array(values) for key, values in rows.items()}
    if len(data["t"]) != TICKS_PER_SEGMENT * len(SEGMENTS):
        raise RuntimeError(f"recorded {len(data['t'])} ticks, expected {TICKS_PER_SEGMENT * len(SEGMENTS)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **data)
    return data


def load_reference(path: Path = DATA_PATH) -> dict[str, np.ndarray]:
    """The stored arrays (see module docstring)."""
    with np.load(path) as f:
        return {key: f[key] for key in f.files}


def plan_of(ref: dict[str, np.ndarray], i: int):
    """The WholeBodyPlan of stored tick i."""
    from robot_stack.wbc import WholeBodyPlan

    fields = {name: ref[name][i] for name in PLAN_ARRAYS}
    for name in PLAN_OPTIONAL:
        fields[name] = ref[name][i] if ref[f"has_{name}"][i] else None
    return WholeBodyPlan(stamp=float(ref["stamp"][i]), gripper_q=float(ref["gripper_q"][i]), **fields)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DATA_PATH, help=f"output file (default {DATA_PATH})")
    args = parser.parse_args()
    data = record(args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KiB, {len(data['t'])} ticks)")


if __name__ == "__main__":
    main()
