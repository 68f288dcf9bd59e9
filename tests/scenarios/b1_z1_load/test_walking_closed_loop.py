"""B1 + Z1 trotting while it holds the 1 kg load (lockstep, nominal MPC, the robot state from the
floating-base estimator on the noisy IMU and encoders, its leg kinematics from the schedule's
stance feet): the walking figures of the run summary (from the plant's truth) against the command.

The fast test trots in place for 1.5 s of gait; the slow ones are the walking checks: 20 s in
place, forward, turning (each: no fall, the mean velocity / yaw rate of the last 15 s within
15 % of the command, stance-foot slip p99 under 5 cm/s over every tick a foot touches, base
height within 3 cm of its reference) and a 100 N lateral push for 0.2 s while trotting.
Backward (-0.3 m/s: tracked, slip p99 6.2 cm/s, feet meeting the ground 20-40 ms before
their touch-down while still moving) and sideways (slip p99 31 cm/s) do not meet the slip
bound yet and are not among them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from robot_stack.scenarios import RunOptions, scenario
from robot_stack.scenarios.b1_z1.gait_log import tracking_ok


def walk(duration_s: float, base_velocity=(0.0, 0.0, 0.0), overrides=(), task_overrides=None) -> dict:
    sc = scenario("b1_z1_load")
    sets = ["walking.gait=\"trot\"", f"walking.base_velocity={list(map(float, base_velocity))}",
            'closed_loop.state_source="estimator"', *overrides]
    if task_overrides is None:
        return sc.run(RunOptions(controller="nominal", duration_s=duration_s, overrides=sets, save_plots=False,
                                 quiet=True)).summary
    from robot_stack.scenarios.b1_z1.loop import ManipulationLoop

    settings = sc.run_settings("nominal", sets)
    controller = sc.controller("nominal", settings, settings.default_task, Path.cwd(), lambda s: None)
    loop = ManipulationLoop(settings, sc.object_type, settings.default_task, controller, task_overrides=task_overrides)
    return sc.summarise(settings, loop.run(duration_s))


def test_trots_in_place_holding_the_load():
    """The gait starts at 1.5 s: by 3 s the feet have swung (apex above 10 cm: 8 cm over the
    3.6 cm stance height of the foot centre) and the robot still stands on its reference."""
    s = walk(3.0)
    assert not s["fell"] and s["wbc_fallback_ticks"] == 0 and s["mpc_failures"] == 0
    assert s["swing_apex_m"] > 0.10
    assert s["base_height_ref_error_max_m"] < 0.01
    assert s["contact_matches_schedule"] > 0.8


WALKS = {
    "in_place": (0.0, 0.0, 0.0),
    "forward": (0.3, 0.0, 0.0),
    "turn": (0.0, 0.0, 0.3),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(WALKS))
def test_walks_as_commanded_for_20_s(name):
    s = walk(20.0, WALKS[name])
    assert not s["fell"] and s["wbc_fallback_ticks"] == 0
    assert s["gait_window_s"] >= 14.9
    assert all(tracking_ok(s).values()), s
    assert s["slip_p99_m_s"] < 0.05, s["slip_p99_m_s"]
    assert s["base_height_ref_error_max_m"] < 0.03


@pytest.mark.slow
def test_a_lateral_push_while_trotting_is_recovered():
    from sim_bridge.tasks import load_task

    base = load_task("load_sin_w2").config.to_dict().get("disturbances", [])
    push = {"type": "base_push", "force": [0.0, 100.0, 0.0], "start_time": 4.0, "duration": 0.2}
    s = walk(8.0, task_overrides={"disturbances": [*base, push]})
    assert not s["fell"] and s["wbc_fallback_ticks"] == 0
    assert s["base_height_ref_error_max_m"] < 0.03
