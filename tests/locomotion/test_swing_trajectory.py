"""SwingTrajectory: end points at rest, continuity, derivatives against finite differences, apex."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.locomotion import SwingTrajectory

START = np.array([0.30, -0.15, 0.00])
END = np.array([0.45, -0.12, 0.04])
DURATION = 0.2
APEX = 0.08


def swing(start=START, end=END, apex=APEX) -> SwingTrajectory:
    return SwingTrajectory(start, end, DURATION, apex)


@pytest.mark.parametrize("start, end", [(START, END), (END, START), (START, START + [0.1, 0.0, 0.0])])
def test_ends_at_rest_and_continuous(start, end):
    s = swing(start, end)
    for phase, point in ((0.0, start), (1.0, end)):
        pos, vel, acc = s.at_phase(phase)
        np.testing.assert_allclose(pos, point, atol=1e-9)
        np.testing.assert_allclose(vel, 0.0, atol=1e-9)
    # one-sided limits: just inside the swing and just outside (the foot resting on the ground)
    for inside, outside, point in ((1e-9, -1e-9, start), (1 - 1e-9, 1 + 1e-9, end)):
        p_in, v_in, a_in = s.at_phase(inside)
        p_out, v_out, a_out = s.at_phase(outside)
        np.testing.assert_allclose(p_in, point, atol=1e-9)
        np.testing.assert_allclose(p_out, point, atol=1e-9)
        np.testing.assert_allclose(v_in, 0.0, atol=1e-9)
        np.testing.assert_allclose(v_out, 0.0, atol=1e-9)
        np.testing.assert_allclose(a_in, 0.0, atol=1e-5)     # ~ 60 u / T^2 per metre: zero in the limit


def test_continuous_through_the_apex():
    s = swing()
    below, above = s.at_phase(0.5 - 1e-9), s.at_phase(0.5 + 1e-9)
    for left, right in zip(below, above):
        np.testing.assert_allclose(left, right, atol=1e-6)


@pytest.mark.parametrize("start, end", [(START, END), (END, START)])
def test_velocity_and_acceleration_match_finite_differences(start, end):
    s = swing(start, end)
    h = 1e-6
    t = np.linspace(0.002, DURATION - 0.002, 96)   # not at the apex: the jerk jumps there (FD error ~ h)
    pos, vel, acc = s.at_time(t)
    pos_plus, vel_plus, _ = s.at_time(t + h)
    pos_minus, vel_minus, _ = s.at_time(t - h)
    np.testing.assert_allclose(vel, (pos_plus - pos_minus) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(acc, (vel_plus - vel_minus) / (2 * h), atol=1e-4)
    np.testing.assert_allclose(acc, (pos_plus - 2 * pos + pos_minus) / h**2, atol=5e-2)


@pytest.mark.parametrize("start, end", [(START, END), (END, START), (START, START)])
def test_apex_above_the_higher_end(start, end):
    s = swing(start, end)
    z = s.at_phase(np.linspace(0.0, 1.0, 10001))[0][:, 2]
    expected = max(start[2], end[2]) + APEX
    assert s.apex_z_m == pytest.approx(expected)
    assert z.max() == pytest.approx(expected, abs=1e-12)
    assert s.at_phase(0.5)[0][2] == pytest.approx(expected, abs=1e-12)
    assert z.min() >= min(start[2], end[2]) - 1e-12            # never below the lower end


def test_horizontal_progress_is_monotone_and_shapes_follow_the_phase():
    s = swing()
    pos, vel, acc = s.at_phase(np.linspace(0.0, 1.0, 101))
    assert pos.shape == vel.shape == acc.shape == (101, 3)
    assert np.all(np.diff(pos[:, 0]) >= 0) and np.all(np.diff(pos[:, 1]) >= 0)
    np.testing.assert_allclose(pos[50, :2], (START[:2] + END[:2]) / 2, atol=1e-12)
    assert s.at_phase(0.3)[0].shape == (3,)


def test_zero_apex_over_flat_ground_stays_on_it():
    s = swing(START, START + [0.1, 0.0, 0.0], apex=0.0)
    pos, vel, acc = s.at_phase(np.linspace(0.0, 1.0, 11))
    np.testing.assert_allclose(pos[:, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(vel[:, 2], 0.0, atol=1e-15)


@pytest.mark.parametrize("kwargs", [{"apex": -0.01}, {"end": [0.0, 0.0]}, {"end": [0.0, np.nan, 0.0]}])
def test_bad_input_is_rejected(kwargs):
    with pytest.raises(ValueError):
        swing(**kwargs)
    with pytest.raises(ValueError):
        SwingTrajectory(START, END, 0.0, APEX)
    with pytest.raises(ValueError):
        swing().at_phase(np.nan)


def test_xy_delay_lifts_before_it_moves_and_stays_continuous():
    """With xy_delay d the foot's x, y stay at lift-off for s <= d and at the foothold for
    s >= 1 - d; position, velocity and acceleration stay continuous (finite differences)."""
    from robot_stack.locomotion import SwingTrajectory

    p0, p1 = np.array([0.1, -0.2, 0.0]), np.array([0.25, -0.15, 0.02])
    curve = SwingTrajectory(p0, p1, 0.24, 0.08, xy_delay=0.1)
    s = np.linspace(0.0, 1.0, 24001)
    pos, vel, acc = curve.at_phase(s)
    early, late = s <= 0.1, s >= 0.9
    np.testing.assert_allclose(pos[early, :2], np.broadcast_to(p0[:2], (early.sum(), 2)), atol=1e-15)
    np.testing.assert_allclose(pos[late, :2], np.broadcast_to(p1[:2], (late.sum(), 2)), atol=1e-12)
    assert pos[np.searchsorted(s, 0.1), 2] > p0[2] + 1e-3          # z has risen by then
    dt = 0.24 * (s[1] - s[0])
    np.testing.assert_allclose(np.diff(pos, axis=0) / dt, 0.5 * (vel[1:] + vel[:-1]), atol=2e-4)
    np.testing.assert_allclose(np.diff(vel, axis=0) / dt, 0.5 * (acc[1:] + acc[:-1]), atol=5e-2)
    assert np.max(np.abs(np.diff(acc, axis=0))) < 0.5               # no jump in acceleration
    with pytest.raises(ValueError, match="xy_delay"):
        SwingTrajectory(p0, p1, 0.24, 0.08, xy_delay=0.5)


def test_a_scalar_phase_gives_the_array_forms_numbers_exactly():
    """The float path of at_phase (one phase) against the array form, bit for bit, at phases
    inside, at and beyond the ends, with and without the xy delay."""
    from robot_stack.locomotion import SwingTrajectory

    phases = np.concatenate([np.linspace(-0.2, 1.2, 1401), [0.0, 0.1, 0.5, 0.9, 1.0]])
    for d in (0.0, 0.1):
        curve = SwingTrajectory(np.array([0.1, -0.2, 0.03]), np.array([0.25, -0.15, 0.036]), 0.24, 0.08, xy_delay=d)
        pos, vel, acc = curve.at_phase(phases)
        for k, s in enumerate(phases):
            for got, want in zip(curve.at_phase(float(s)), (pos[k], vel[k], acc[k])):
                np.testing.assert_array_equal(got, want)
