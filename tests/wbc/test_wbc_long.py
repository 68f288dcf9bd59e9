"""Longer closed-loop runs (slow): 20 s standing, repeated pushes with an arm swing."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.slow
def test_stands_twenty_seconds(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    log = loop.run(20.0, lambda t, q0: ctrl.hold_plan(t, q0))
    q = np.array(log.q)
    assert np.max(np.abs(q[:, 2] - loop.q0[2])) < 2e-3
    assert ctrl.fallback_ticks == 0


@pytest.mark.slow
def test_repeated_pushes_with_arm_swing(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    arm = ctrl.arm_task.q_indices
    swing = np.array([0.0, 0.9, -0.6, 0.0, 0.0, 0.0])

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.leg_q = None
        p.arm_q = q0[arm] + swing * (1.0 + np.sin(2 * np.pi * 0.4 * t))
        return p

    for k in range(4):
        direction = 1.0 if k % 2 == 0 else -1.0
        log = loop.run(2.0, plan_fn, push=(loop.plant.time + 0.5, loop.plant.time + 0.7,
                                          (0.0, direction * 300.0, 0.0)))
        q = np.array(log.q)
        assert np.max(np.abs(q[:, 2] - loop.q0[2])) < 0.05
    assert ctrl.fallback_ticks == 0
    assert min(d for d in log.min_distance) > ctrl.self_collision.d_safe - 0.01
