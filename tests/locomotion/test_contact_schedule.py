"""ContactSchedule: timing against hand-computed tables, the horizon rule, start / stop."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from robot_stack.config import Config
from robot_stack.locomotion import ContactSchedule, read_gait_settings

from .gait_fixtures import FEET, MPC_STAGE_S, trot

# Trot, period 0.5 s, duty 0.6, started at t = 0 with no lead: FL + RR swing [0, 0.2), [0.5, 0.7),
# [1.0, 1.2) ...; FR + RL swing [0.25, 0.45), [0.75, 0.95) ... Columns FR, FL, RR, RL; 1 = stance.
STANCE_TABLE = [
    (-0.10, (1, 1, 1, 1)),    # before the start
    (0.00, (1, 0, 0, 1)),     # FL + RR lift off at the start (half-open swing [lift-off, touch-down))
    (0.10, (1, 0, 0, 1)),
    (0.19, (1, 0, 0, 1)),
    (0.21, (1, 1, 1, 1)),     # double support
    (0.25, (0, 1, 1, 0)),     # FR + RL lift off
    (0.30, (0, 1, 1, 0)),
    (0.44, (0, 1, 1, 0)),
    (0.46, (1, 1, 1, 1)),
    (0.50, (1, 0, 0, 1)),
    (0.69, (1, 0, 0, 1)),
    (0.72, (1, 1, 1, 1)),
    (0.80, (0, 1, 1, 0)),
    (0.97, (1, 1, 1, 1)),
    (1.10, (1, 0, 0, 1)),
]


def started_trot(**changes) -> ContactSchedule:
    schedule = ContactSchedule(trot(**changes))
    assert schedule.start(0.0) == 0.0
    return schedule


@pytest.mark.parametrize("t, expected", STANCE_TABLE)
def test_stance_flags_against_hand_table(t, expected):
    assert started_trot().stance(t).tolist() == [bool(e) for e in expected]


def test_stance_flags_on_a_wall_clock():
    """The same table with the phase anchored at a large wall-clock time."""
    origin = 1.7e9
    schedule = ContactSchedule(trot(), phase_origin_s=origin)
    assert schedule.start(origin) == origin
    for t, expected in STANCE_TABLE:
        assert schedule.stance(origin + t).tolist() == [bool(e) for e in expected], t


def test_phases_and_next_events_by_hand():
    s = started_trot()
    state = s.state(0.30)
    # FR, RL: swing since 0.25 (0.2 s long); FL, RR: stance from touch-down 0.2 to lift-off 0.5
    np.testing.assert_allclose(state.phase, [0.25, 1.0 / 3.0, 1.0 / 3.0, 0.25], atol=1e-12)
    np.testing.assert_allclose(state.next_liftoff_s, [0.75, 0.5, 0.5, 0.75], atol=1e-12)
    np.testing.assert_allclose(state.next_touchdown_s, [0.45, 0.7, 0.7, 0.45], atol=1e-12)
    state = s.state(0.10)
    np.testing.assert_allclose(state.phase[1:3], [0.5, 0.5], atol=1e-12)
    assert state.phase[0] == 0.0 and state.phase[3] == 0.0   # FR, RL: first stance, no touch-down before it
    np.testing.assert_allclose(state.next_liftoff_s, [0.25, 0.5, 0.5, 0.25], atol=1e-12)
    np.testing.assert_allclose(state.next_touchdown_s, [0.45, 0.2, 0.2, 0.45], atol=1e-12)
    # exactly at a lift-off the foot is in swing, phase 0, and the next lift-off is a period later
    state = s.state(0.25)
    assert state.phase[0] == 0.0 and state.next_liftoff_s[0] == pytest.approx(0.75)
    np.testing.assert_allclose(s.next_liftoff_s(0.3), [0.75, 0.5, 0.5, 0.75])


# Stages of 0.07 s from t = 0 (nodes 0, 0.07, ..., 0.56). Columns FR, FL, RR, RL; 1 = stance.
STAGE_TABLE = [
    (1, 0, 0, 1),   # [0.00, 0.07)
    (1, 0, 0, 1),   # [0.07, 0.14)
    (1, 0, 0, 1),   # [0.14, 0.21)  FL, RR touch down at 0.20: 1/7 stance, a minority
    (1, 1, 1, 1),   # [0.21, 0.28)  FR, RL lift off at 0.25: 3/7 swing, stance by majority
    (0, 1, 1, 0),   # [0.28, 0.35)
    (0, 1, 1, 0),   # [0.35, 0.42)
    (1, 1, 1, 1),   # [0.42, 0.49)  FR, RL touch down at 0.45: 4/7 stance
    (1, 0, 0, 1),   # [0.49, 0.56)  FL, RR lift off at 0.50: 1/7 stance
]


def test_stage_flags_over_a_horizon_against_hand_table():
    s = started_trot()
    nodes = 0.07 * np.arange(9)
    assert s.stage_stance(nodes).astype(int).tolist() == [list(r) for r in STAGE_TABLE]
    fraction = s.stage_stance_fraction(nodes)
    np.testing.assert_allclose(fraction[2], [1, 1 / 7, 1 / 7, 1], atol=1e-9)
    np.testing.assert_allclose(fraction[3], [4 / 7, 1, 1, 4 / 7], atol=1e-9)
    np.testing.assert_allclose(fraction[6], [4 / 7, 1, 1, 4 / 7], atol=1e-9)
    np.testing.assert_allclose(fraction[7], [1, 1 / 7, 1 / 7, 1], atol=1e-9)


def test_stage_flags_before_the_start_are_all_stance():
    s = ContactSchedule(trot(transition_s=0.3))
    assert s.start(0.1) == 0.5
    nodes = np.linspace(0.0, 0.5, 6)
    assert s.stage_stance(nodes).all()
    np.testing.assert_allclose(s.stage_stance_fraction(nodes), 1.0)


def test_stage_straddling_a_switch_at_its_middle_is_stance_for_both_pairs():
    """Duty 1/2: one pair lands as the other lifts off; a stage centred on that switch keeps
    every foot in stance (a whole-stage rule would leave no foot in contact)."""
    s = started_trot(duty_factor=0.5)
    flags = s.stage_stance(np.array([0.2, 0.3]))
    assert flags.tolist() == [[True, True, True, True]]
    np.testing.assert_allclose(s.stage_stance_fraction(np.array([0.2, 0.3])), 0.5, atol=1e-12)


def test_stage_flags_match_a_fine_sampling_of_the_stance():
    s = started_trot()
    rng = np.random.default_rng(3)
    nodes = np.cumsum(np.r_[0.03, rng.uniform(0.02, 0.12, 12)])
    fraction = s.stage_stance_fraction(nodes)
    for k in range(nodes.size - 1):
        samples = np.linspace(nodes[k], nodes[k + 1], 1001)[:-1]
        sampled = np.mean([s.stance(t) for t in samples], axis=0)
        np.testing.assert_allclose(fraction[k], sampled, atol=2e-3)


def test_bad_node_times_are_rejected():
    s = started_trot()
    for bad in ([0.0], [0.0, 0.0], [0.2, 0.1], [0.0, math.nan]):
        with pytest.raises(ValueError):
            s.stage_stance(np.array(bad))


# -- start / stop ---------------------------------------------------------------------

def test_start_waits_for_the_next_liftoff_after_the_lead():
    s = ContactSchedule(trot(transition_s=0.3))
    # earliest 0.1 + 0.3 = 0.4: FR + RL would lift off at 0.25 / 0.75, FL + RR at 0.5 -> 0.5
    assert s.start(0.1) == 0.5
    for t in (0.1, 0.3, 0.45, 0.49):          # the pattern has FR, RL in swing at 0.3: still standing
        assert s.stance(t).all(), t
    assert s.stance(0.55).tolist() == [True, False, False, True]
    assert s.stance(0.8).tolist() == [False, True, True, False]
    np.testing.assert_allclose(s.next_liftoff_s(0.2), [0.75, 0.5, 0.5, 0.75])


def test_start_may_begin_with_the_second_pair():
    s = ContactSchedule(trot())
    assert s.start(0.1) == 0.25                # FR + RL lift off first
    assert s.stance(0.2).all()
    assert s.stance(0.3).tolist() == [False, True, True, False]
    assert s.stance(0.55).tolist() == [True, False, False, True]


def test_stand_trot_stand():
    s = ContactSchedule(trot(transition_s=0.3))
    assert s.start(0.1) == 0.5
    # stop at 1.6 takes effect at 1.9: FL + RR (lift-off 1.5) and FR + RL (1.75) finish; no lift-off at 2.0
    assert s.stop(1.6) == pytest.approx(1.95)
    assert s.stance(1.55).tolist() == [True, False, False, True]
    assert s.stance(1.8).tolist() == [False, True, True, False]
    for t in (1.96, 2.05, 2.1, 2.3, 2.6, 10.0):
        assert s.stance(t).all(), t
    assert np.all(np.isinf(s.next_liftoff_s(1.96)))
    assert np.all(np.isinf(s.next_touchdown_s(1.96)))
    np.testing.assert_allclose(s.next_liftoff_s(1.6), [1.75, math.inf, math.inf, 1.75])
    assert s.all_down_s(1.6) == pytest.approx(1.95)
    assert s.intervals == [(0.5, pytest.approx(1.9))]


def test_stop_in_mid_swing_lets_the_swing_finish():
    s = started_trot()
    # FL + RR swing [1.5, 1.7); a stop at 1.6 cancels FR + RL's lift-off at 1.75
    assert s.stop(1.6) == pytest.approx(1.7)
    assert s.stance(1.65).tolist() == [True, False, False, True]
    for t in (1.7, 1.75, 1.8, 2.0, 2.1):
        assert s.stance(t).all(), t


def test_stop_before_the_first_liftoff_cancels_the_start():
    s = ContactSchedule(trot(transition_s=0.3))
    assert s.start(0.1) == 0.5
    assert s.stop(0.15) == 0.15
    assert s.intervals == []
    assert all(s.stance(t).all() for t in np.linspace(0.0, 2.0, 201))


def test_start_cancels_a_pending_stop_without_breaking_the_pattern():
    s = ContactSchedule(trot(transition_s=0.3))
    s.start(0.1)
    s.stop(1.0)                                # effective 1.3
    assert s.start(1.1) == 1.5                 # the first lift-off at or after the stop's 1.3
    reference = ContactSchedule(trot(transition_s=0.3))
    reference.start(0.1)
    for t in np.linspace(0.0, 3.0, 601):
        assert s.stance(t).tolist() == reference.stance(t).tolist(), t


def test_repeated_commands_change_nothing_and_order_is_enforced():
    s = ContactSchedule(trot(transition_s=0.3))
    assert s.start(0.1) == 0.5
    assert s.start(0.12) == 0.5
    assert s.stop(0.15) == 0.15 and s.intervals == []   # effective 0.45, before the first lift-off: cancelled
    assert s.stop(0.16) == 0.16                         # standing: a no-op
    with pytest.raises(ValueError):
        s.start(0.1)
    with pytest.raises(ValueError):
        s.stop(math.nan)


def test_commands_never_change_the_schedule_before_their_lead():
    """Property: a command at t_cmd leaves every state before t_cmd + transition_s as it was;
    no swing is cut short; every foot is down from all_down_s on."""
    rng = np.random.default_rng(7)
    lead = 0.35
    for _ in range(8):
        s = ContactSchedule(trot(transition_s=lead))
        t_cmd = 0.0
        for _ in range(6):
            t_cmd += rng.uniform(0.0, 0.9)
            before = copy.deepcopy(s)
            (s.start if rng.random() < 0.5 else s.stop)(t_cmd)
            for t in np.linspace(t_cmd - 0.5, t_cmd + lead, 40, endpoint=False):
                assert s.stance(t).tolist() == before.stance(t).tolist()
        s.stop(t_cmd + 1.0)
        end = s.all_down_s(t_cmd + 1.0)
        times = np.arange(-0.1, end + 1.0, 0.002)
        stance = np.array([s.stance(t) for t in times])
        assert stance[times >= end + 1e-9].all()
        assert stance.sum(axis=1).min() >= 2                    # a trot of duty 0.6 never has one foot down
        for i in range(len(FEET)):
            edges = np.flatnonzero(np.diff(stance[:, i].astype(int)))
            lengths = np.diff(times[edges])[::2]                 # stance -> swing ... swing -> stance
            np.testing.assert_allclose(lengths, 0.2, atol=4e-3)


def test_stand_gait_never_lifts_a_foot():
    stand = read_gait_settings(Config({"gait": {"name": "stand", "feet": list(FEET), "max_vx_m_s": 0.0,
                                                "max_vy_m_s": 0.0, "max_wz_rad_s": 0.0}}).table("gait"),
                               mpc_stage_s=MPC_STAGE_S)
    s = ContactSchedule(stand)
    assert s.start(0.0) == math.inf
    state = s.state(1.0)
    assert state.stance.all() and np.all(np.isinf(state.next_liftoff_s))
    assert s.stage_stance(np.linspace(0.0, 1.0, 16)).all()
    assert s.stop(2.0) == 2.0
