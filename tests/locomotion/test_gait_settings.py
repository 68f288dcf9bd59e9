"""Gait settings: the example files parse; every bad input is a ConfigError naming its key."""

from __future__ import annotations

import pytest

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.locomotion import (ContactSchedule, GaitSettings, check_gait, load_gait_settings,
                                    read_gait_settings)

from .gait_fixtures import FEET, MPC_STAGE_S, trot, trot_table

GAITS = repo_configs_dir() / "gaits"


def read(table: dict, *, mpc_stage_s: float = MPC_STAGE_S, **kwargs) -> GaitSettings:
    return read_gait_settings(Config({"gait": table}, "test.toml").table("gait"), mpc_stage_s=mpc_stage_s, **kwargs)


def test_example_trot_file():
    gait = load_gait_settings(GAITS / "trot.toml", mpc_stage_s=MPC_STAGE_S)
    assert gait.name == "trot" and gait.feet == FEET
    assert gait.period_s == 0.6 and gait.duty_factor == 0.6 and gait.swing_height_m == 0.08
    assert gait.swing_xy_delay == 0.1
    assert gait.phase_offsets == (0.5, 0.0, 0.0, 0.5)
    assert gait.swing_s == pytest.approx(0.24) and gait.stance_s == pytest.approx(0.36)
    assert gait.foothold.k_v_s == 0.03 and gait.foothold.capture_point is False
    assert (gait.max_vx_m_s, gait.max_vy_m_s, gait.max_wz_rad_s) == (0.5, 0.3, 0.5)
    schedule = ContactSchedule(gait)
    # transition_s = 1 s: lift-offs at 0.3 + 0.6 k (FR + RL) and 0.6 k (FL + RR); the first at or after 1 s
    assert schedule.start(0.0) == pytest.approx(1.2)


def test_example_stand_file():
    gait = load_gait_settings(GAITS / "stand.toml", mpc_stage_s=MPC_STAGE_S)
    assert gait.name == "stand" and not gait.walks and gait.feet == FEET
    assert gait.swing_s == 0.0 and ContactSchedule(gait).stance(3.0).all()


def test_overrides_apply_and_are_named():
    gait = load_gait_settings(GAITS / "trot.toml", mpc_stage_s=MPC_STAGE_S, overrides=["gait.period_s=0.5"])
    assert gait.period_s == 0.5
    with pytest.raises(ConfigError, match=r"gait\.period_s.*from --set gait\.period_s=fast"):
        load_gait_settings(GAITS / "trot.toml", mpc_stage_s=MPC_STAGE_S, overrides=["gait.period_s=fast"])
    with pytest.raises(ConfigError, match=r"unknown key 'gait\.perod_s'.*did you mean 'gait\.period_s'"):
        load_gait_settings(GAITS / "trot.toml", mpc_stage_s=MPC_STAGE_S, overrides=["gait.perod_s=0.6"])


def test_a_trot_at_duty_one_half_is_accepted():
    assert trot(duty_factor=0.5).duty_factor == 0.5


BAD = [
    # (changes to the trot table, the key the error must name, a phrase of the error)
    ({"duty_factor": 0.4}, "gait.duty_factor", "leaves no foot in stance"),
    ({"duty_factor": 0.45, "phase_offsets": [0.5, 0.0, 0.0, 0.5]}, "gait.duty_factor", "no foot in stance"),
    ({"duty_factor": 1.0}, "gait.duty_factor", "must be < 1"),
    ({"duty_factor": 1.2}, "gait.duty_factor", "<= 1.0"),
    ({"duty_factor": 0.0}, "gait.duty_factor", "> 0"),
    ({"duty_factor": 0.9}, "gait.duty_factor", "shorter than one MPC stage"),    # swing 0.05 s < 1/15 s
    ({"period_s": 0.12, "duty_factor": 0.5}, "gait.period_s", "shorter than two MPC stages"),
    ({"period_s": 0.0}, "gait.period_s", "> 0"),
    ({"period_s": "0.5"}, "gait.period_s", "must be a number"),
    ({"period_s": None}, "gait.period_s", "is missing"),
    ({"swing_height_m": -0.01}, "gait.swing_height_m", ">= 0"),
    ({"swing_height_m": None}, "gait.swing_height_m", "is missing"),
    ({"transition_s": -1.0}, "gait.transition_s", ">= 0"),
    ({"phase_offsets": [0.5, 0.0, 0.0]}, "gait.phase_offsets", "one entry per foot"),
    ({"phase_offsets": [0.5, 0.0, 0.0, 1.0]}, "gait.phase_offsets", "[0, 1)"),
    ({"phase_offsets": [0.25, 0.0, 0.0, 0.25]}, "gait.phase_offsets", "half a period apart"),
    ({"phase_offsets": [0.5, 0.0, 0.5, 0.5]}, "gait.phase_offsets", "two equal groups"),
    ({"phase_offsets": [0.5, "0", 0.0, 0.5]}, "gait.phase_offsets[1]", "must be a number"),
    ({"phase_offsets": 0.5}, "gait.phase_offsets", "must be list"),
    ({"name": "gallop"}, "gait.name", "expected one of"),
    ({"name": 3}, "gait.name", "must be str"),
    ({"feet": "FR_foot"}, "gait.feet", "must be list"),
    ({"feet": []}, "gait.feet", "at least 1"),
    ({"feet": ["FR_foot", "FL_foot", "FL_foot", "RL_foot"]}, "gait.feet", "each foot once"),
    ({"max_vx_m_s": -0.5}, "gait.max_vx_m_s", ">= 0"),
    ({"max_wz_rad_s": None}, "gait.max_wz_rad_s", "is missing"),
    ({"swing_hieght_m": 0.1}, "gait.swing_hieght_m", "did you mean 'gait.swing_height_m'"),
    ({"foothold": {"k_v_s": 0.03, "capture_point": 1}}, "gait.foothold.capture_point", "must be bool"),
    ({"foothold": {"k_v_s": -0.03}}, "gait.foothold.k_v_s", ">= 0"),
    ({"foothold": {"k_v": 0.03}}, "gait.foothold.k_v", "unknown key"),
    ({"foothold": None}, "gait.foothold", "is missing"),
]


@pytest.mark.parametrize("changes, key, phrase", BAD)
def test_bad_input_names_the_key(changes, key, phrase):
    with pytest.raises(ConfigError) as info:
        read(trot_table(**changes))
    message = str(info.value)
    assert message.startswith("test.toml"), message
    assert f"'{key}'" in message, message
    assert phrase in message, message


def test_period_check_uses_the_given_stage_length():
    table = trot_table(period_s=0.3, duty_factor=0.5)
    assert read(table, mpc_stage_s=0.15).period_s == 0.3                  # exactly two stages
    with pytest.raises(ConfigError, match=r"'gait\.period_s'.*two MPC stages"):
        read(table, mpc_stage_s=0.151)
    with pytest.raises(ValueError):
        read(table, mpc_stage_s=0.0)


@pytest.mark.parametrize("command, key", [((0.6, 0.0, 0.0), "gait.max_vx_m_s"), ((-0.6, 0.0, 0.0), "gait.max_vx_m_s"),
                                          ((0.0, 0.25, 0.0), "gait.max_vy_m_s"), ((0.0, 0.0, -0.7), "gait.max_wz_rad_s"),
                                          ((float("nan"), 0.0, 0.0), "gait.max_vx_m_s")])
def test_a_velocity_command_beyond_the_limit_names_both_keys(command, key):
    with pytest.raises(ConfigError) as info:
        read(trot_table(), base_velocity_cmd=command, command_key="task.base_velocity_cmd")
    assert f"'{key}'" in str(info.value) and "'task.base_velocity_cmd'" in str(info.value)


def test_a_velocity_command_within_the_limits_passes():
    assert read(trot_table(), base_velocity_cmd=(0.5, -0.2, 0.5)).name == "trot"


def test_a_stand_takes_no_walking_command_and_needs_no_timing():
    stand = {"name": "stand", "feet": list(FEET), "max_vx_m_s": 0.0, "max_vy_m_s": 0.0, "max_wz_rad_s": 0.0}
    assert read(stand, base_velocity_cmd=(0.0, 0.0, 0.0)).period_s is None
    with pytest.raises(ConfigError, match=r"'gait\.max_vx_m_s'.*vx = 0\.1"):
        read(stand, base_velocity_cmd=(0.1, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"'gait\.swing_height_m' must be >= 0"):
        read({**stand, "swing_height_m": -0.1})


def test_check_gait_names_the_table_it_came_from():
    table = Config({"robot": {"gait": trot_table()}}, "scenario.toml").table("robot").table("gait")
    gait = read_gait_settings(table, mpc_stage_s=MPC_STAGE_S)
    with pytest.raises(ConfigError, match=r"scenario\.toml: key 'robot\.gait\.period_s'"):
        check_gait(gait, table, mpc_stage_s=0.5)


def test_an_unchecked_gait_is_refused_by_the_schedule():
    incomplete = GaitSettings(name="trot", feet=FEET, max_vx_m_s=0.0, max_vy_m_s=0.0, max_wz_rad_s=0.0)
    with pytest.raises(ValueError):
        ContactSchedule(incomplete)
    flight = GaitSettings(name="trot", feet=FEET, period_s=0.5, duty_factor=0.3, swing_height_m=0.1,
                          phase_offsets=(0.5, 0.0, 0.0, 0.5), transition_s=0.0, max_vx_m_s=0.0, max_vy_m_s=0.0,
                          max_wz_rad_s=0.0)
    with pytest.raises(ValueError):
        ContactSchedule(flight)
