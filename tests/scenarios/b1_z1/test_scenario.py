"""The manipulation scenarios (scenario.py) as the registry gives them: their controllers, default
tasks and the errors of a bad run request, for the load and the door alike."""

import pytest

from robot_stack.scenarios import RunOptions, scenario

LEARNED_AND_BASELINES = {"nominal", "ground_truth", "offset", "singletask", "multitask", "nn"}


def test_load_registered_in_scenarios():
    sc = scenario("b1_z1_load")
    assert set(sc.controllers) == LEARNED_AND_BASELINES
    assert sc.default_task(sc.config()) == "load_sin_w2"


def test_door_registered_in_scenarios():
    sc = scenario("b1_z1_door")
    assert sc.default_task(sc.config()) == "door_friction_2p5kg"
    assert {"nominal", "ground_truth", "offset", "singletask", "multitask"} <= set(sc.controllers)


@pytest.mark.parametrize("name,bad_controller,bad_mode", [("b1_z1_load", "mpc", "warp"),
                                                         ("b1_z1_door", "pid", "distributed-lockstep")])
def test_bad_controller_and_mode_are_clear_errors(name, bad_controller, bad_mode):
    sc = scenario(name)
    with pytest.raises(ValueError, match=f"unknown controller '{bad_controller}'.*nominal, ground_truth"):
        sc.run(RunOptions(controller=bad_controller))
    with pytest.raises(ValueError, match="lockstep, realtime"):
        sc.run(RunOptions(controller="nominal", mode=bad_mode))
