"""raibert_foothold: the closed form on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_stack.locomotion import command_velocity_world, raibert_foothold

BASE = np.array([1.0, 2.0, 0.5])        # base at touch-down, m
HIP = np.array([0.3, -0.15, -0.05])     # hip - base at touch-down (world axes), m; z is unused
STANCE_S = 0.3
K_V = 0.03


def test_standing_still_puts_the_foot_under_the_hip():
    p = raibert_foothold(BASE, HIP, [0.0, 0.0], [0.0, 0.0], 0.0, STANCE_S, K_V)
    np.testing.assert_allclose(p, [1.3, 1.85, 0.0], atol=1e-12)


def test_walking_forward_with_a_velocity_error():
    # v_cmd T_st / 2 = (0.06, 0); k_v (v - v_cmd) = 0.03 (0.1, 0.1) = (0.003, 0.003)
    p = raibert_foothold(BASE, HIP, [0.5, 0.1, 0.2], [0.4, 0.0, 0.0], 0.0, STANCE_S, K_V, ground_height_m=0.02)
    np.testing.assert_allclose(p, [1.363, 1.853, 0.02], atol=1e-12)


def test_capture_point_term():
    # sqrt(0.5 / 9.81) = 0.2257618205: (k_v + 0.2257618205) (0.1, 0.1) adds 0.02257618205 more
    p = raibert_foothold(BASE, HIP, [0.5, 0.1], [0.4, 0.0], 0.0, STANCE_S, K_V,
                         base_height_m=0.5, gravity_m_s2=9.81)
    np.testing.assert_allclose(p, [1.3855761820, 1.8755761820, 0.0], atol=1e-9)


def test_yaw_rate_turns_the_hip_offset_by_half_a_stance():
    # wz T_st / 2 = pi / 2: the offset (0.3, -0.15) turns to (0.15, 0.3)
    wz = math.pi / STANCE_S
    p = raibert_foothold(BASE, HIP, [0.0, 0.0], [0.0, 0.0], wz, STANCE_S, K_V)
    np.testing.assert_allclose(p, [1.15, 2.3, 0.0], atol=1e-12)
    # small turn: 0.5 rad/s over 0.15 s = 0.075 rad
    c, s = math.cos(0.075), math.sin(0.075)
    p = raibert_foothold(BASE, HIP, [0.0, 0.0], [0.0, 0.0], 0.5, STANCE_S, K_V)
    np.testing.assert_allclose(p[:2], [1.0 + 0.3 * c + 0.15 * s, 2.0 + 0.3 * s - 0.15 * c], atol=1e-12)


def test_all_feet_at_once_match_one_by_one():
    hips = np.array([[0.3, -0.15, 0.0], [0.3, 0.15, 0.0], [-0.3, -0.15, 0.0], [-0.3, 0.15, 0.0]])
    args = ([0.3, -0.1], [0.25, 0.05], 0.4, STANCE_S, K_V)
    together = raibert_foothold(BASE, hips, *args, base_height_m=0.5, gravity_m_s2=9.81)
    assert together.shape == (4, 3)
    for i, hip in enumerate(hips):
        np.testing.assert_allclose(together[i], raibert_foothold(BASE, hip, *args, base_height_m=0.5,
                                                                 gravity_m_s2=9.81), atol=1e-15)


def test_command_velocity_in_world_axes():
    np.testing.assert_allclose(command_velocity_world(0.4, 0.1, math.pi / 2), [-0.1, 0.4], atol=1e-12)


@pytest.mark.parametrize("kwargs", [{"base_height_m": 0.5}, {"base_height_m": -0.5, "gravity_m_s2": 9.81},
                                    {"stance_s": -0.1}, {"v_world": [np.nan, 0.0]}, {"hip": [0.3, 0.1]}])
def test_bad_input_is_rejected(kwargs):
    args = {"v_world": [0.0, 0.0], "stance_s": STANCE_S, "hip": HIP, **kwargs}
    extra = {k: v for k, v in kwargs.items() if k in ("base_height_m", "gravity_m_s2")}
    with pytest.raises(ValueError):
        raibert_foothold(BASE, args["hip"], args["v_world"], [0.0, 0.0], 0.0, args["stance_s"], K_V, **extra)
