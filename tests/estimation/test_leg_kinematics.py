"""LegKinematics (compiled CasADi) against Pinocchio's forward kinematics at random joint states."""

import numpy as np

from estimation_test_support import BASE_CONFIG
from robot_stack.estimation import FloatingBaseEstimator


def test_leg_kinematics_equal_pinocchio():
    est = FloatingBaseEstimator.from_config(BASE_CONFIG)
    rng = np.random.default_rng(4)
    for _ in range(50):
        jq, jv, omega = rng.uniform(-1.5, 1.5, 19), rng.uniform(-5, 5, 19), rng.uniform(-2, 2, 3)
        r_ref, dr_ref = est.leg_kinematics_pinocchio(jq, jv, omega)
        r, dr = est.kinematics(jq, jv, omega)
        np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dr, dr_ref, rtol=0, atol=1e-12)
