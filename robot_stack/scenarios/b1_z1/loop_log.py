"""The per-MPC-tick log of a B1 + Z1 manipulation run, from the lockstep loop or a recording."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LoopLog:
    """One run, an entry per MPC tick unless noted (SI units; the object's units are its own:
    m and m/s for a load, rad and rad/s for a door)."""

    t_s: np.ndarray                  # (n,) the stamp of the state each plan started from
    object_q: np.ndarray             # (n, n_q) measured object position
    object_v: np.ndarray             # (n, n_q) measured object velocity
    object_q_true: np.ndarray        # (n, n_q) true object position
    object_ref: np.ndarray           # (n, nx - 12) the object's MPC reference at stage 0
    f_ee_plan_n: np.ndarray          # (n, 3) N, the plan's first gripper force
    f_ee_applied_n: np.ndarray       # (n, 3) N, the gripper force the newest plan applies at t
    base_height_m: np.ndarray        # (n,) true base height
    base_height0_m: float            # the true base height at the start
    k: np.ndarray                    # (n, n_parameters) the error model's coefficients
    y: np.ndarray                    # (n,) measured error
    z: np.ndarray                    # (n, d) the error model's inputs
    e_pred: np.ndarray               # (n,) the model's prediction at z with the current K
    rti_ms: np.ndarray               # (n,) RTI step: preparation + feedback
    disturbance: np.ndarray          # (n,) the task's first disturbance value (N or N m)
    grasp_error_m: np.ndarray        # (n,) |tool point - grasp point| (true; NaN from a recording)
    base_plan_height_m: np.ndarray   # (n,) the plan's base height one stage ahead
    statuses: list[str] = field(default_factory=list)
    wbc_fallback_ticks: int = 0
    fell: bool = False               # the run stopped early: base height off by 4 fall tolerances
    tau_plan: np.ndarray | None = None   # (n, 18) N m, joint torques of the plan's first input (torque rows only)
    tau_max: np.ndarray | None = None    # (18,) N m, the MPC's torque bounds (None: no torque rows)
    q_final: np.ndarray | None = None    # (26,) the robot's true Pinocchio q at the end (lockstep only)
    y_true: np.ndarray | None = None     # (n,) the true error: y at the plant's true object state and
                                         # acceleration (lockstep only); y - y_true is y's noise
    caution: dict | None = None          # a cautious run's planned constrained state and back-off per tick
                                         # (ObjectPlanner.caution_log; lockstep runs of `robot-stack run`)
    gait: object | None = None           # a walking run's gait_log.GaitLog (every WBC tick; lockstep only)


def loop_statistics(log: LoopLog) -> dict:
    """Run length [s], MPC ticks and failures, WBC fallback ticks, RTI step median / p99 [ms]
    (first tick excluded) and the final K."""
    ms = log.rti_ms[1:] if log.rti_ms.size > 1 else log.rti_ms
    return {
        "duration_s": float(log.t_s[-1]) if log.t_s.size else 0.0,
        "mpc_ticks": int(log.t_s.size),
        "mpc_failures": int(sum(s != "ok" for s in log.statuses)),
        "wbc_fallback_ticks": int(log.wbc_fallback_ticks),
        "rti_ms_median": float(np.median(ms)),
        "rti_ms_p99": float(np.percentile(ms, 99)),
        "k_final": log.k[-1].tolist(),
    }
