"""Bad input: a clear error naming what is wrong."""

import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.models import robot
from sim_bridge import scenes
from sim_bridge.plant import Plant
from sim_bridge.tasks import load_task


def test_unknown_scene_task_and_robot_names():
    with pytest.raises(ConfigError, match="unknown scene 'b2'"):
        scenes.build("b2")
    with pytest.raises(ConfigError, match="unknown task 'no_such_task'"):
        load_task("no_such_task")
    with pytest.raises(ConfigError, match="unknown robot 'b2'"):
        robot("b2")


@pytest.mark.parametrize("overrides, message", [
    ({"load": {"mass": -1.0}}, "load.mass"),
    ({"load": {"radius": 0.0}}, "load.radius"),
    ({"floor": {"friction": [-0.5, 0.0, 0.0]}}, "floor.friction"),
    ({"physics": {"timestep": -0.001}}, "physics.timestep"),
])
def test_out_of_range_scene_parameters(overrides, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        scenes.build("b1_z1_load", **overrides)


@pytest.mark.parametrize("door, message", [
    ({"box_mass": -2.0}, "door.box_mass"),
    ({"damping": -1.0}, "door.damping"),
    ({"box_friction_coefficient": -0.1}, "door.box_friction_coefficient"),
    ({"grasp": "glue"}, "door.grasp"),
])
def test_out_of_range_door_parameters(door, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        scenes.build("b1_z1_door", door=door)


def test_ballbot_bad_parameters_and_perturbations():
    with pytest.raises(ConfigError, match=r"robot\.ball\.mass"):
        scenes.build("ballbot", robot={"ball": {"mass": -2.65}})
    with pytest.raises(ConfigError, match="perturbed mass"):
        robot("ballbot", perturbation={"arm_link3": {"mass_offset": -5.0}})
    with pytest.raises(ConfigError, match="names no link"):
        robot("ballbot", perturbation={"arm_link9": {"mass_offset": 0.1}})


def test_missing_config_key():
    task = load_task("load_constant", disturbances=[{"type": "load_force_sine", "amplitude": 3.0}])
    with pytest.raises(ConfigError, match=r"disturbances\[0\]\.frequency' is missing"):
        Plant(task)
    with pytest.raises(ConfigError, match="missing noise levels for"):
        Plant(load_task("b1_z1_stand", scene="b1_z1_load"))  # no noise level for object_q, object_v


def test_disturbance_needs_the_right_scene():
    with pytest.raises(ConfigError, match="needs a scene with a load"):
        Plant("b1_z1_stand", disturbances=[{"type": "load_force_constant", "value": 1.0}])


def test_plant_rejects_bad_commands_and_time():
    plant = Plant("b1_z1_stand")
    plant.step(0.0)
    with pytest.raises(ValueError, match=r"inputs\['tau'\] must have shape \(19,\)"):
        plant.step(0.001, {"tau": np.zeros(12)})
    with pytest.raises(ValueError, match=r"inputs\['tau'\] must be finite"):
        plant.step(0.002, {"tau": np.full(19, np.nan)})
    plant.step(0.01)
    with pytest.raises(ValueError, match="before the plant time"):
        plant.step(0.005)
    with pytest.raises(ValueError, match="t must be finite"):
        plant.step(float("nan"))


def test_misspelt_overrides_are_errors():
    with pytest.raises(ConfigError, match="override 'door.dampng' names no key"):
        scenes.build("b1_z1_door", door={"dampng": 1.0})
    with pytest.raises(ConfigError, match="override 'doorr' names no key"):
        scenes.build("b1_z1_door", doorr={"damping": 1.0})
    with pytest.raises(ConfigError, match="override 'sede' names no key"):
        load_task("door_free", sede=3)
    with pytest.raises(ConfigError, match="override 'door.stiffnes' names no key"):
        Plant("door_free", scene_overrides={"door": {"stiffnes": 3.0}})
