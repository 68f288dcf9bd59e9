"""The manipulation core as runtime nodes (nodes.py; configs/launch/b1_z1_load.toml and
b1_z1_door.toml): the launch configs' budgets, the plant's start posture, the nodes' fallbacks,
a warm MPC node and the controllers through the node params."""

import math

import numpy as np
import pytest

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.messages import Message
from robot_stack.scenarios import scenario
from robot_stack.scenarios.b1_z1.loop import NOISE_VAR_INFO, solver_options
from robot_stack.scenarios.b1_z1.nodes import (ManipulationEstimatorNode, ManipulationMpcNode, ManipulationPlantNode,
                                               ManipulationWbcNode)
from robot_stack.scenarios.b1_z1.planner import ObjectPlanner
from robot_stack.scenarios.b1_z1.standing import standing_configuration
from robot_stack.scenarios.b1_z1_door.door_object import DoorObject
from robot_stack.scenarios.b1_z1_load import load_object as lo
from robot_stack.schemas.b1_z1 import B1Z1_ESTIMATE, B1Z1_SENSORS, B1Z1_TAU, OBJECT_PLAN
from sim_bridge.b1_z1_plant_node import B1Z1PlantNode

LOAD, DOOR = scenario("b1_z1_load"), scenario("b1_z1_door")


def _params(node: str, sc=LOAD) -> Config:
    return Config.load(sc.launch_path).table("nodes").table(node).table("params")


def _node_params(**params) -> Config:
    """Node params of the load scenario (every manipulation node names its scenario)."""
    return Config.from_dict({"scenario": "b1_z1_load", **params})


def _msg(schema, data, stamp):
    return Message(schema, 0, stamp, 0.0, {k: np.asarray(v, float) for k, v in data.items()})


def test_launch_config_holds_the_budgets():
    spec = load_launch_config(LOAD.launch_path)
    assert [n.name for n in spec.nodes] == ["plant", "estimator", "mpc", "wbc"]
    mpc, wbc = spec.node("mpc"), spec.node("wbc")
    assert (mpc.rate_hz, mpc.min_rate_hz, mpc.compute_p99_ms) == (70.0, 69.0, 14.0)
    assert (wbc.rate_hz, wbc.min_rate_hz, wbc.compute_p99_ms) == (400.0, 398.0, 2.5)
    assert spec.max_deadline_miss_fraction == 0.005
    plant, est = spec.node("plant"), spec.node("estimator")
    # the 400 Hz chain: plant -> estimator -> WBC in each 2.5 ms period, each waiting for the
    # input of its period (fresh at most one period: the previous one is a period older)
    assert plant.rate_hz == est.rate_hz == wbc.rate_hz == 400.0
    assert plant.offset_s < est.offset_s < wbc.offset_s < 1.0 / 400.0
    for node, port in ((est, "sensors"), (wbc, "estimate")):
        inp = node.inputs[port]
        assert 0 < inp.wait_s < 1.0 / 400.0 and inp.wait_s + node.offset_s < inp.wait_age_s < 1.0 / 400.0
    # rate-monotonic above Zenoh's threads; the estimator above the WBC it shares a core with;
    # the WBC's own Zenoh threads at its priority, above the MPC's
    from robot_stack.runtime.node_process import ns_priority, transport_priority
    assert ns_priority(spec, "estimator") > ns_priority(spec, "wbc") > ns_priority(spec, "mpc")
    assert ns_priority(spec, "plant") > ns_priority(spec, "mpc")
    assert ns_priority(spec, "mpc") < transport_priority(spec, "wbc") == ns_priority(spec, "wbc")
    # plant + MPC on one core, estimator + WBC on the other
    assert plant.cpus == mpc.cpus and est.cpus == wbc.cpus and set(mpc.cpus).isdisjoint(wbc.cpus)


def test_door_launch_config_holds_the_budgets_and_the_load_placement():
    door, load = load_launch_config(DOOR.launch_path), load_launch_config(LOAD.launch_path)
    assert [n.name for n in door.nodes] == ["plant", "estimator", "mpc", "wbc"]
    mpc, wbc = door.node("mpc"), door.node("wbc")
    assert (mpc.rate_hz, mpc.min_rate_hz, mpc.compute_p99_ms) == (70.0, 69.0, 14.0)
    assert (wbc.rate_hz, wbc.min_rate_hz, wbc.compute_p99_ms) == (400.0, 398.0, 2.5)
    assert door.max_deadline_miss_fraction == 0.005
    for name in ("plant", "estimator", "mpc", "wbc"):
        a, b = door.node(name), load.node(name)
        assert (a.rate_hz, a.cpus, a.offset_s, a.priority, a.transport_priority, a.tick_grid_s) == \
            (b.rate_hz, b.cpus, b.offset_s, b.priority, b.transport_priority, b.tick_grid_s), name
        assert {p: (i.wait_s, i.wait_age_s) for p, i in a.inputs.items()} == \
            {p: (i.wait_s, i.wait_age_s) for p, i in b.inputs.items()}, name
    assert door.node("mpc").params["controller"] == "multitask"


def test_standing_configuration_is_the_plant_start():
    plant = ManipulationPlantNode(_params("plant"), np.random.default_rng(0), 1000.0)
    q = plant.step(0.0, {})["sensors"]["q_pin"]
    np.testing.assert_array_equal(standing_configuration(), q)


def test_start_configuration_is_the_door_plant_start():
    plant = ManipulationPlantNode(_params("plant", DOOR), np.random.default_rng(0), 1000.0)
    out = plant.step(0.0, {})["sensors"]
    np.testing.assert_allclose(DoorObject(DOOR.settings()).start_configuration(), out["q_pin"], atol=1e-12)
    assert out["object_q"].shape == (1,) and abs(out["object_q"][0]) < 0.01   # the door closed


def test_node_fallbacks():
    rng = np.random.default_rng(0)
    plant = ManipulationPlantNode(_params("plant"), rng, 1000.0)
    sensors = plant.step(0.0, {})["sensors"]
    est = ManipulationEstimatorNode(_params("estimator"), rng, 1000.0)
    mpc = ManipulationMpcNode(_params("mpc"), rng, 70.0)
    wbc = ManipulationWbcNode(_params("wbc"), rng, 400.0)
    assert est.step(0.0, {}) == {} and mpc.step(0.0, {}) == {} and wbc.step(0.0, {}) == {}
    out = est.step(0.0, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.0)})["estimate"]
    # no plan yet: y is measured against the load's weight held (f_ee = m g)
    assert out["error_y"].shape == (1,) and np.isfinite(out["error_y"][0])
    assert out["error_z"][0] == pytest.approx(sensors["object_q"][2])
    assert est.step(0.0, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.0)}) == {}   # no newer reading
    bad = dict(sensors, object_q=np.array([np.nan, 0.0, 0.0]))
    assert est.step(0.001, {"sensors": _msg(B1Z1_SENSORS, bad, 0.001)}) == {}     # NaN: skipped, counted
    assert est.scalars()["rejected_readings"] == 1.0
    assert "estimate" in est.step(0.001, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.001)})  # next good one
    # the WBC without a plan: its posture hold, counted
    tau = wbc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, out, 0.0)})["tau"]["tau"]
    assert tau.shape == (19,) and np.all(np.isfinite(tau))
    assert wbc.wbc.fallback_counts["no_plan"] == 1
    plan = mpc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, out, 0.0)})["plan"]
    n_u = len(lo.INPUTS) + len(lo.SLACK_INPUTS)  # 15 forces + the soft rows' shared slacks
    N = LOAD.settings().ocp.N
    assert plan["x"].shape == (N + 1, 18) and plan["u"].shape == (N, n_u) and plan["k"].tolist() == [0.0]


def test_mpc_node_is_warm_before_its_first_tick():
    """The node converges its OCP at the start posture when built: the first real tick is a
    warm RTI step, with about as few QP iterations as a steady one and far fewer than a cold one."""
    rng = np.random.default_rng(0)
    sensors = ManipulationPlantNode(_params("plant"), rng, 1000.0).step(0.0, {})["sensors"]
    est = ManipulationEstimatorNode(_params("estimator"), rng, 1000.0)
    out = est.step(0.0, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.0)})["estimate"]
    mpc = ManipulationMpcNode(_params("mpc"), rng, 70.0)
    assert mpc.warm_up_plan.status == "ok" and mpc.warm_up_plan.sqp_iterations > 1
    # the guessed start (load at the tool point) is where the plant puts the load
    np.testing.assert_allclose(mpc.obj.start_object_state(standing_configuration())[0], sensors["object_q"], atol=0.01)
    mpc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, out, 0.0)})
    warm = mpc.scalars()["qp_iterations"]
    settings = LOAD.settings()
    q0 = standing_configuration()
    cold = ObjectPlanner(lo.LoadObject(settings), mpc.error_model, q0, solver_options(settings))
    cold.set_origin(q0, np.zeros(25), sensors["object_q"])
    plan, _ = cold.step(0.0, q0, np.zeros(25), sensors["object_q"], np.zeros(3), mpc.k)
    assert 0 < warm <= 8 and plan.qp_iterations >= 2 * warm


def test_door_mpc_node_is_warm_before_its_first_tick():
    mpc = ManipulationMpcNode(Config.from_dict({"scenario": "b1_z1_door", "controller": "nominal", "task": "door_free"}),
                              np.random.default_rng(0), 70.0)
    assert mpc.warm_up_plan.status == "ok" and mpc.warm_up_plan.sqp_iterations > 1


def test_bad_node_params_are_clear_errors():
    with pytest.raises(ConfigError, match="state_source"):
        ManipulationEstimatorNode(_node_params(state_source="oracle"), np.random.default_rng(0), 1000.0)
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        ManipulationMpcNode(_node_params(controller="pid"), np.random.default_rng(0), 70.0)
    with pytest.raises(ValueError, match="at most at the physics rate"):
        ManipulationPlantNode(_node_params(task="load_sin_w2"), np.random.default_rng(0), 2000.0)


def test_start_posture_overrides_and_plant_task_overrides():
    q = standing_configuration({"joint2": 0.5})
    assert q[7 + 12 + 1] == 0.5 and q[7 + 12] == 0.0                # joint1, joint2 follow the 12 leg joints
    with pytest.raises(ValueError, match="nope"):
        standing_configuration({"nope": 1.0})
    params = Config.from_dict({"task": "load_sin_w2", "seed": 0, "task_overrides": {
        "scene_overrides": {"robot": {"home": {"joint_q": {"joint2": 0.5}}}}}})
    plant = B1Z1PlantNode(params, np.random.default_rng(0), 1000.0)
    np.testing.assert_array_equal(plant.step(0.0, {})["sensors"]["q_pin"], q)


def test_controllers_through_node_params(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    gt = ManipulationMpcNode(_node_params(controller="ground_truth", task="load_sin_w2"), rng, 70.0)
    assert not gt.controller.adapt and gt.k == pytest.approx([3.0, 0.0])   # 3 sin(4 pi z) N on 1 kg
    monkeypatch.chdir(tmp_path)                                        # models_dir is relative to the cwd
    with pytest.raises(RuntimeError, match="train it first"):
        ManipulationMpcNode(_node_params(controller="offset"), rng, 70.0)
    from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel

    model = ErrorModel([ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[1.0], prior_mean=[-0.5])],
                       input_names=["load_z"], output_names=["load_acc_z"], method="offset",
                       info={NOISE_VAR_INFO: 1.0})
    from robot_stack.scenarios.b1_z1.controllers import model_path

    path = model_path(LOAD.settings(), tmp_path, "offset")
    path.parent.mkdir(parents=True)
    model.save(path)
    node = ManipulationMpcNode(_node_params(controller="offset"), rng, 70.0)
    assert node.controller.adapt and node.k.tolist() == [-0.5]
    wbc = ManipulationWbcNode(_node_params(controller="offset"), rng, 400.0)
    assert wbc.error_model.method == "offset"


def test_a_plant_node_below_the_physics_rate_steps_the_physics_to_each_tick():
    """At 400 Hz the node steps the 1 kHz physics to each tick's time: 2 or 3 steps on a 1 ms
    tick grid (0, 2, 5, 7 ms), the floor of the time on an exact 2.5 ms period; the reading is
    stamped with the physics time, and the same torque held over the steps gives the state of
    a 1 kHz node that holds it."""
    params = Config.from_dict({"task": "load_sin_w2", "seed": 1})
    slow = B1Z1PlantNode(params, np.random.default_rng(0), 400.0)
    fast = B1Z1PlantNode(params, np.random.default_rng(0), 1000.0)
    ahead = B1Z1PlantNode(params, np.random.default_rng(0), 400.0)
    for k, (t, physics_t) in enumerate([(0.0, 0.0), (0.002, 0.002), (0.005, 0.005), (0.0075, 0.007)]):
        tau = {"tau": _msg(B1Z1_TAU, {"tau": np.full(19, 0.5)}, t)}   # a new command each tick (no hold)
        out = slow.step(t, tau)["sensors"]
        assert slow.plant.time == pytest.approx(physics_t, abs=1e-12)
        # stepped ahead after publishing: the same readings at each tick, the physics at the next
        out_ahead = ahead.step(t, tau)["sensors"]
        for key, value in out.items():
            np.testing.assert_array_equal(out_ahead[key], value)
        ahead.after_publish(t)
        assert ahead.plant.time == pytest.approx(math.floor((t + 0.0025) * 1000 + 1e-9) / 1000, abs=1e-12)
    for i in range(8):
        fast.step(i * 0.001, {"tau": _msg(B1Z1_TAU, {"tau": np.full(19, 0.5)}, i * 0.001)})
    np.testing.assert_array_equal(slow.plant.data.qpos, fast.plant.data.qpos)


def test_mpc_node_prepares_after_publish_and_solves_that_qp_at_the_next_tick():
    """prepare = after_publish: the first tick prepares and solves (nothing prepared yet); after
    it, after_publish prepares the next QP with that tick's parameters and the reference at the
    next tick's expected time; the next tick only solves it. With prepare = with_measurement the
    tick prepares itself and after_publish does nothing."""
    rng = np.random.default_rng(0)
    sensors = ManipulationPlantNode(_params("plant"), rng, 1000.0).step(0.0, {})["sensors"]
    est = ManipulationEstimatorNode(_params("estimator"), rng, 1000.0)
    out = est.step(0.0, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.0)})["estimate"]
    params = _params("mpc")
    assert params.string("prepare") == "after_publish"            # the launch configs' real-time scheme
    mpc = ManipulationMpcNode(params, rng, 70.0)
    calls = []
    prepare = mpc.planner.solver.prepare
    mpc.planner.solver.prepare = lambda: calls.append(1) or prepare()
    dt = 1.0 / 70.0
    mpc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, out, 0.0)})
    assert len(calls) == 1
    mpc.after_publish(0.0)
    assert len(calls) == 2
    np.testing.assert_allclose(mpc.planner.solver.get_parameter("x_ref"), mpc.planner.reference(dt), atol=0.0)
    mpc.step(dt, {"estimate": _msg(B1Z1_ESTIMATE, out, dt)})
    assert len(calls) == 2 and mpc.scalars()["plan_ok"] == 1.0
    assert mpc.scalars()["prep_ms"] > 0.0 and mpc.scalars()["feedback_ms"] > 0.0
    # the other scheme
    same = ManipulationMpcNode(Config.from_dict({**params.to_dict(), "prepare": "with_measurement"}), rng, 70.0)
    n = []
    prepare2 = same.planner.solver.prepare
    same.planner.solver.prepare = lambda: n.append(1) or prepare2()
    for t in (0.0, dt):
        same.step(t, {"estimate": _msg(B1Z1_ESTIMATE, out, t)})
        same.after_publish(t)
    assert len(n) == 2


def test_wbc_node_holds_its_posture_on_the_last_estimate_for_estimate_hold_s_then_publishes_nothing():
    """No fresh plan: the WBC's posture hold (counted in fallback_ticks). No fresh estimate: the
    same posture hold on the last estimate while at most estimate_hold_s old (tick time), then
    no torque at all (the plant's drivers hold); a fresh estimate ends it."""
    rng = np.random.default_rng(0)
    sensors = ManipulationPlantNode(_params("plant"), rng, 1000.0).step(0.0, {})["sensors"]
    est = ManipulationEstimatorNode(_params("estimator"), rng, 1000.0).step(
        0.0, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.0)})["estimate"]
    wbc = ManipulationWbcNode(Config.from_dict(dict(_params("wbc").to_dict(), estimate_hold_s=0.01)), rng, 400.0)
    assert wbc.estimate_hold_s == 0.01
    tau0 = wbc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, est, 0.0)})["tau"]["tau"]
    assert wbc.scalars()["fallback_ticks"] == 1.0 and wbc.scalars()["estimate_hold_active"] == 0.0
    for k, t in enumerate((0.0025, 0.005, 0.0075, 0.01)):
        out = wbc.step(t, {})
        assert wbc.scalars()["estimate_hold_active"] == 1.0
        assert wbc.scalars()["fallback_ticks"] == 2.0 + k
        # the posture hold at the same (q, v) as the first tick: the same torques
        np.testing.assert_allclose(out["tau"]["tau"], tau0, rtol=0, atol=1e-9)
    assert wbc.step(0.0125, {}) == {} and wbc.scalars()["estimate_hold_active"] == 0.0
    assert wbc.scalars()["fallback_ticks"] == 5.0     # nothing computed
    assert "tau" in wbc.step(0.015, {"estimate": _msg(B1Z1_ESTIMATE, est, 0.015)})
    assert wbc.scalars()["estimate_hold_active"] == 0.0
    default = ManipulationWbcNode(_params("wbc"), rng, 400.0)
    assert default.estimate_hold_s == 0.05
    assert default.step(0.0, {}) == {}                 # no estimate ever: nothing to hold on
    # with a fresh plan the QP goes on at the last estimate (it carries the weight; a posture
    # hold at a frozen state would not): the torque of a tick given that estimate again
    mpc = ManipulationMpcNode(_params("mpc"), rng, 70.0)
    plan = {"plan": _msg(OBJECT_PLAN, mpc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, est, 0.0)})["plan"], 0.0)}
    twin = ManipulationWbcNode(_params("wbc"), rng, 400.0)
    for node in (default, twin):
        node.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, est, 0.0), **plan})
    held = default.step(0.0025, plan)["tau"]["tau"]
    assert default.scalars()["estimate_hold_active"] == 1.0 and default.scalars()["qp"] == 1.0
    again = twin.step(0.0025, {"estimate": _msg(B1Z1_ESTIMATE, est, 0.0), **plan})["tau"]["tau"]
    np.testing.assert_array_equal(held, again)
    assert default.scalars()["fallback_ticks"] == twin.scalars()["fallback_ticks"] == 0.0
