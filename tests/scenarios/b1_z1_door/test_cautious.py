"""The door stop and the cautious back-off of the door MPC: OCP rows, the scene's stop, the figures,
a short cautious closed loop."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.stats import norm

from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel
from robot_stack.mpc.uncertainty_propagation import HorizonPropagation
from robot_stack.scenarios import scenario
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1_door.door_object import (INPUT_NAMES, OUTPUT_NAMES, STOP_BACKOFF, DoorObject,
                                                          stop_angle, stop_figures)

DOOR = scenario("b1_z1_door")
CAUTIOUS = ["mpc.cautious.enabled=true", "mpc.cautious.constant_variance=0.5"]


def test_default_ocp_has_no_door_stop_row():
    obj = DoorObject(DOOR.settings())
    ocp = _ocp(obj)
    assert STOP_BACKOFF not in [b.name for b in ocp.parameter_blocks]
    assert "door_stop" not in [c.name for c in ocp.constraints]
    assert obj.plant_overrides() == DoorObject(DOOR.settings()).plant_overrides()
    assert "door_stop" not in obj.plant_overrides().get("scene_overrides", {})
    assert obj.caution(ocp) is None


def _ocp(obj: DoorObject):
    from robot_stack.models import robot
    from robot_stack.scenarios.b1_z1.rigid_body import rigid_body

    q0 = obj.start_configuration()
    return obj.build_ocp(rigid_body(robot("b1_z1"), q0)[0], nominal_model(INPUT_NAMES, OUTPUT_NAMES)[0], q0)


def test_stop_angle_is_the_offset_above_the_target():
    s = DOOR.settings(["mpc.door_stop.enabled=true", "mpc.door_stop.offset_deg=4.0"])
    target = max(p[1] for p in s.reference.points)
    assert stop_angle(s) == pytest.approx(target + math.radians(4.0), abs=1e-15)
    obj = DoorObject(s)
    ocp = _ocp(obj)
    row = next(c for c in ocp.constraints if c.name == "door_stop")
    assert row.soft and row.ub[0] == pytest.approx(stop_angle(s)) and row.lb[0] == -np.inf
    assert obj.caution(ocp) is None                     # the stop without caution: no back-off
    assert obj.plant_overrides()["scene_overrides"]["door_stop"]["angle"] == pytest.approx(stop_angle(s))
    assert "robot" in obj.plant_overrides()["scene_overrides"]          # the arm's home stays


def test_cautious_controllers_switch_the_option_on():
    s = DOOR.run_settings("nominal_cautious")
    assert s.mpc.cautious.enabled and s.mpc.stop_enabled
    assert not DOOR.run_settings("nominal").mpc.stop_enabled
    s = DOOR.run_settings("multitask_cautious", ["mpc.cautious.inflation_level=0.99"])
    assert s.adaptation.inflation_level == pytest.approx(0.99)
    assert DOOR.run_settings("multitask", ["mpc.cautious.inflation_level=0.99"]).adaptation.inflation_level == 0.0
    assert {"multitask_cautious", "nominal_cautious"} <= set(DOOR.controllers)


def _pushed_door(stop_overrides: dict | None, torque_nm: float = 40.0, seconds: float = 1.5) -> float:
    """The largest hinge angle (rad) of the door scene pushed open by a constant torque (gravity and
    contacts off, no grasp: the door alone against its range), with the stop's scene overrides."""
    from sim_bridge import scenes
    from sim_bridge.tasks import load_task

    over = {"door": {"grasp": "none"}, **(stop_overrides or {})}
    model = scenes.build_from_config(load_task("door_free", scene_overrides=over).scene_config())
    model.opt.gravity[:] = 0.0
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    data = mujoco.MjData(model)
    j = model.joint("door_hinge")
    qadr, dadr = int(model.jnt_qposadr[j.id]), int(model.jnt_dofadr[j.id])
    top = -np.inf
    for _ in range(int(seconds / model.opt.timestep)):
        data.qfrc_applied[dadr] = torque_nm
        mujoco.mj_step(model, data)
        top = max(top, float(data.qpos[qadr]))
    return top


def test_the_scene_stop_holds_the_hinge():
    s = DOOR.settings(["mpc.door_stop.enabled=true"])
    stop = stop_angle(s)
    over = {"door_stop": DoorObject(s).plant_overrides()["scene_overrides"]["door_stop"]}
    assert _pushed_door(None) > stop + math.radians(10.0)                  # without it the door swings past
    # with it the hinge stops there: a 40 N m push from rest hits it at ~3.7 rad/s
    assert _pushed_door(over) < stop + math.radians(0.5)
    assert _pushed_door(over, torque_nm=10.0, seconds=3.0) < stop + math.radians(0.2)


def test_stop_figures_count_violations_and_impacts():
    stop = 0.5
    a = np.array([0.40, 0.49, 0.5005, 0.502, 0.49, 0.45, 0.4999, 0.51, 0.3])
    f = stop_figures(a, stop, contact_tol_rad=0.002)
    assert f["door_stop_violations"] == 3
    assert f["door_stop_violation_max_deg"] == pytest.approx(math.degrees(0.01))
    assert f["door_stop_impacts"] == 2
    assert stop_figures(np.full(5, 0.2), stop)["door_stop_violations"] == 0
    assert stop_figures(np.full(5, 0.2), stop)["door_stop_violation_max_deg"] == 0.0


@pytest.fixture(scope="module")
def cautious_offset_run():
    """1.5 s lockstep, the cautious door stop with an adapting offset model (P from its adapter)."""
    settings = DOOR.settings(["mpc.cautious.enabled=true"])
    comp = ComponentModel(ConstantFeatures(2), prior_var=[4.0], noise_var=[1.0])
    model = ErrorModel([comp], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, method="offset")
    loop = ManipulationLoop(settings, DoorObject, "door_friction_1p6kg", Controller("offset", model, np.zeros(1), True))
    log = loop.run(1.5)
    return settings, loop, log


def test_cautious_lockstep_run(cautious_offset_run):
    settings, loop, log = cautious_offset_run
    s = DOOR.summarise(settings, log)
    assert not s["fell"] and s["mpc_failures"] == 0
    c = loop.planner.caution_log()
    assert c["backoff"].shape == (len(log.t_s), settings.ocp.N + 1)
    cap = math.radians(settings.mpc.cautious.max_backoff_deg)
    assert np.all(np.isfinite(c["backoff"])) and np.all(c["backoff"] >= 0) and np.all(c["backoff"] <= cap + 1e-15)
    assert np.all(c["backoff"][:, 0] == 0) and np.all(c["backoff"][:, 2] > 0)
    # the P it used is the adapter's
    assert loop.planner.caution.covariance() is loop.adapter.cov
    assert c["beta"] == pytest.approx(norm.ppf(settings.mpc.cautious.level))


def test_the_door_backoff_is_beta_std_at_the_iterate(cautious_offset_run):
    """Recomputed with HorizonPropagation on the planner's solver: what the preparation set."""
    settings, loop, _ = cautious_offset_run
    planner = loop.planner
    solver = planner.solver
    b = planner.caution.update(solver)
    X, U, _ = solver.layout.split(solver.w)
    std = HorizonPropagation(planner.ocp, planner.ocp.x[12]).evaluate(X, U, solver.parameters,
                                                                     loop.adapter.cov)[2][:, 0]
    expected = np.minimum(norm.ppf(settings.mpc.cautious.level) * std, math.radians(settings.mpc.cautious.max_backoff_deg))
    np.testing.assert_allclose(solver.get_parameter(STOP_BACKOFF)[:, 0], expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b, expected, rtol=1e-9, atol=1e-15)


def test_nominal_cautious_lockstep_run():
    """nominal_cautious: the nominal model, a constant Var(e): a back-off without an adapter."""
    settings = DOOR.run_settings("nominal_cautious", CAUTIOUS[1:])
    controller = Controller("nominal_cautious", *nominal_model(INPUT_NAMES, OUTPUT_NAMES), adapt=False)
    loop = ManipulationLoop(settings, DoorObject, "door_free", controller)
    log = loop.run(1.0)
    assert not DOOR.summarise(settings, log)["fell"]
    c = loop.planner.caution_log()
    assert np.all(c["backoff"][:, 3] > 0)
    # a constant variance: the same back-off whatever the adapter would say (there is none)
    assert loop.adapter is None and loop.planner.caution.covariance()[0][0, 0] == pytest.approx(0.5)


def test_the_switching_task_replaces_the_box_at_3_s():
    """door_box_switch: the 1.6 kg box's mass and friction until 3 s, the 5.35 kg one's after."""
    from sim_bridge.plant import Plant

    switching, light, heavy = Plant("door_box_switch"), Plant("door_friction_1p6kg"), Plant("door_friction_5p35kg")
    d = switching.disturbances[0]
    box, dof = d.body_id, d.dof_adr
    for t in (0.0, 1.0, 2.999):
        out = switching.step(t, {})
    assert switching.model.body_mass[box] == light.model.body_mass[box] == pytest.approx(1.6)
    assert switching.model.dof_frictionloss[dof] == pytest.approx(light.model.dof_frictionloss[dof])
    assert out["ground_truth"]["disturbance"][0] == 0.0
    out = switching.step(3.001, {})
    assert switching.model.body_mass[box] == pytest.approx(heavy.model.body_mass[box]) == pytest.approx(5.35)
    assert switching.model.dof_frictionloss[dof] == pytest.approx(heavy.model.dof_frictionloss[dof], rel=1e-12)
    assert out["ground_truth"]["disturbance"][0] == pytest.approx(0.4 * 9.81 * 0.6 * (5.35 - 1.6))
