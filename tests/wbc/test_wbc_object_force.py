"""The end-effector force enters the dynamics as J_ee^T f_ee: a load the plan announces is carried."""

from __future__ import annotations

import numpy as np

LOAD_FORCE_WORLD = np.array([0.0, 0.0, -19.62])   # N on the robot: a 2 kg load hanging at the tool point
ARM_OFFSET = np.array([0.0, 0.5, -0.5, 0.0, 0.0, 0.0])  # rad from home: away from joint3's limit at 0
GRIPPER_Q = -0.3                                  # rad, away from the gripper's limit at 0


def _run_with_load(ctrl, closed_loop, announced: np.ndarray) -> tuple[float, float]:
    import mujoco

    loop = closed_loop(ctrl)
    m, d = loop.plant.model, loop.plant.data
    body = m.body("gripperStator").id
    site = m.site("tool_point").id
    arm = ctrl.arm_task.q_indices

    target = loop.q0[arm] + ARM_OFFSET

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.arm_q = target
        p.gripper_q = GRIPPER_Q
        p.ee_force_on_robot_world = announced
        return p

    errors = []

    def apply_load(t, q, v, tau, c):
        errors.append(np.max(np.abs(q[arm] - target)))

    # the load acts on every physics step: wrap the plant's step to write xfrc_applied first
    step = loop.plant.step

    def loaded_step(t, inputs=None):
        mujoco.mj_kinematics(m, d)
        lever = d.site_xpos[site] - d.xipos[body]
        d.xfrc_applied[body, 0:3] = LOAD_FORCE_WORLD
        d.xfrc_applied[body, 3:6] = np.cross(lever, LOAD_FORCE_WORLD)
        return step(t, inputs)

    loop.plant.step = loaded_step
    loop.run(1.5, plan_fn, on_tick=apply_load)
    return float(np.max(errors[-100:])), float(abs(loop.out["ground_truth"]["q_pin"][2] - loop.q0[2]))


def test_announced_load_is_compensated(make_controller, closed_loop):
    ctrl = make_controller()
    err_known, dz_known = _run_with_load(ctrl, closed_loop, LOAD_FORCE_WORLD)
    assert ctrl.fallback_ticks == 0
    assert np.allclose(ctrl.ee_force_on_robot_world, LOAD_FORCE_WORLD, atol=0.5)
    unknown = make_controller()
    err_unknown, _ = _run_with_load(unknown, closed_loop, np.zeros(3))
    # measured: 1.7e-3 rad with the force in the plan vs 0.46 rad without
    assert err_known < 0.05 * err_unknown
    assert err_known < 5e-3
    assert dz_known < 5e-3
