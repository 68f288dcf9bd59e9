"""b1_z1_load as runtime nodes (configs/launch/b1_z1_load.toml): the same closed loop as the
single-process lockstep loop, the nodes' fallbacks, and a multi-process run."""

import math

import numpy as np
import pytest

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.messages import Message
from robot_stack.scenarios import RunOptions
from robot_stack.scenarios.b1_z1_load import run
from robot_stack.scenarios.b1_z1_load import closed_loop as cl
from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop, scenario_config
from robot_stack.scenarios.b1_z1_load import mpc_model as mm
from robot_stack.scenarios.b1_z1_load.controllers import nominal_model
from robot_stack.scenarios.b1_z1_load.nodes import (B1Z1_ESTIMATE, B1Z1EstimatorNode, LoadMpcNode, LoadWbcNode,
                                                    standing_configuration)
from robot_stack.scenarios.b1_z1_load.process_set import LAUNCH_PATH, launch_overrides, run_process_set
from sim_bridge.b1_z1_plant_node import B1Z1_SENSORS, B1Z1_TAU, B1Z1PlantNode

STEP = ["closed_loop.height_reference=[[0.0, 0.0], [0.3, 0.10]]"]


def _params(node: str) -> Config:
    return Config.load(LAUNCH_PATH).table("nodes").table(node).table("params")


def _msg(schema, data, stamp):
    return Message(schema, 0, stamp, 0.0, {k: np.asarray(v, float) for k, v in data.items()})


def test_launch_config_holds_the_issue_budgets():
    spec = load_launch_config(LAUNCH_PATH)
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


def test_run_overrides_reach_every_controller_node():
    cfg = scenario_config(['closed_loop.state_source="estimator"'])
    spec = load_launch_config(LAUNCH_PATH, launch_overrides(cfg, "ground_truth", "load_constant", 3, STEP))
    assert spec.node("plant").params == {"task": "load_constant", "seed": 3}
    assert spec.node("estimator").params["state_source"] == "estimator"
    for name in ("estimator", "mpc", "wbc"):
        p = spec.node(name).params
        assert (p["controller"], p["task"], p["overrides"]) == ("ground_truth", "load_constant", STEP)
    assert spec.seed == 3


def test_standing_configuration_is_the_plant_start():
    plant = B1Z1PlantNode(_params("plant"), np.random.default_rng(0), 1000.0)
    q = plant.step(0.0, {})["sensors"]["q_pin"]
    np.testing.assert_array_equal(standing_configuration(), q)


def test_node_fallbacks():
    rng = np.random.default_rng(0)
    plant = B1Z1PlantNode(_params("plant"), rng, 1000.0)
    sensors = plant.step(0.0, {})["sensors"]
    est = B1Z1EstimatorNode(_params("estimator"), rng, 1000.0)
    mpc = LoadMpcNode(_params("mpc"), rng, 70.0)
    wbc = LoadWbcNode(_params("wbc"), rng, 400.0)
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
    n_u = len(mm.INPUTS) + len(mm.SLACK_INPUTS)  # 15 forces + the soft rows' shared slacks
    N = scenario_config([]).table("ocp").integer("N")
    assert plan["x"].shape == (N + 1, 18) and plan["u"].shape == (N, n_u) and plan["k"].tolist() == [0.0]


def test_mpc_node_is_warm_before_its_first_tick():
    """The node converges its OCP at the start posture when built: the first real tick is a
    warm RTI step, with about as few QP iterations as a steady one and far fewer than a cold one."""
    rng = np.random.default_rng(0)
    sensors = B1Z1PlantNode(_params("plant"), rng, 1000.0).step(0.0, {})["sensors"]
    est = B1Z1EstimatorNode(_params("estimator"), rng, 1000.0)
    out = est.step(0.0, {"sensors": _msg(B1Z1_SENSORS, sensors, 0.0)})["estimate"]
    mpc = LoadMpcNode(_params("mpc"), rng, 70.0)
    assert mpc.warm_up_plan.status == "ok" and mpc.warm_up_plan.sqp_iterations > 1
    # the guessed start (load at the tool point) is where the plant puts the load
    np.testing.assert_allclose(mpc.planner.start_object_state(standing_configuration())[0], sensors["object_q"], atol=0.01)
    mpc.step(0.0, {"estimate": _msg(B1Z1_ESTIMATE, out, 0.0)})
    warm = mpc.scalars()["qp_iterations"]
    cold = cl.LoadPlanner(mpc.cfg, mpc.error_model, standing_configuration(), np.zeros(25), sensors["object_q"])
    plan, _ = cold.step(0.0, standing_configuration(), np.zeros(25), sensors["object_q"], np.zeros(3), mpc.k)
    assert 0 < warm <= 8 and plan.qp_iterations >= 2 * warm


def test_bad_node_params_are_clear_errors():
    with pytest.raises(ConfigError, match="state_source"):
        B1Z1EstimatorNode(Config.from_dict({"state_source": "oracle"}), np.random.default_rng(0), 1000.0)
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        LoadMpcNode(Config.from_dict({"controller": "pid"}), np.random.default_rng(0), 70.0)
    with pytest.raises(ValueError, match="at most at the physics rate"):
        B1Z1PlantNode(Config.from_dict({"task": "load_sin_w2"}), np.random.default_rng(0), 2000.0)


def test_lockstep_node_set_gives_the_single_process_loop(tmp_path):
    """The launch config in the runtime's in-process lockstep vs closed_loop.run_loop, 2.5 s,
    nominal MPC, 10 cm step at 0.3 s. They differ by the node set's 400 Hz exchange (the
    plant's readings every 2.5 ms instead of 1 ms, the WBC's torque applied from the plant's
    next tick: 2-3 ms of command delay instead of 1) and by the sensor noise draws, nothing
    else: measured load positions agree to a few mm (the load sensor noise), the end points
    to 3 mm, the robot stands in both."""
    cfg = scenario_config(STEP)
    model, k0 = nominal_model()
    a = run_loop(cfg, "load_sin_w2", model, k0, False, 2.5)
    opts = RunOptions(controller="nominal", mode="lockstep", record=str(tmp_path / "run.rrd"), overrides=STEP,
                      quiet=True)
    fields, b = run_process_set(cfg, opts, "load_sin_w2", 2.5, lambda s: None)
    assert fields["exit_code"] == 0 and len(set(fields["pids"].values())) == 1   # one process
    assert abs(b.t.size - a.t.size) <= 1 and b.t[0] == 0.0
    for axis in range(3):
        d = np.interp(a.t, b.t, b.load_pos[:, axis]) - a.load_pos[:, axis]
        assert np.sqrt(np.mean(d ** 2)) < 0.004 and np.abs(d).max() < 0.01
    assert b.load_pos[-1, 2] == pytest.approx(a.load_pos[-1, 2], abs=0.003)
    np.testing.assert_allclose(b.load_ref[-1], a.load_ref[-1], atol=1e-12)    # same reference
    assert b.load_pos[-1, 2] - b.load_pos[0, 2] > 0.07                         # the load tracks the step
    assert np.abs(b.base_height - b.base_height0).max() < 0.005               # the robot stands
    # one posture-hold tick: the WBC's first (at 0.4 ms) comes before the MPC's first plan (0.9 ms)
    assert b.wbc_fallbacks <= 1 and all(s == "ok" for s in b.statuses)
    df = np.interp(a.t, b.t, b.f_ee[:, 2]) - a.f_ee[:, 2]
    assert np.sqrt(np.mean(df ** 2)) < 1.0                                     # N, of a 7-18 N range


@pytest.mark.slow
def test_realtime_process_set_has_four_processes(tmp_path):
    """Four processes on the wall clock (bounded: 2 s plus start-up), judged from the recording.
    Slow: it starts SCHED_FIFO processes. Nothing here depends on timing (on a saturated
    machine the robot may even fall: README, Known limits)."""
    from robot_stack.runtime.inspect_recording import inspect_recording

    s = run(RunOptions(controller="nominal", mode="realtime", duration_s=2.0, record=str(tmp_path / "rt.rrd"),
                       plots=str(tmp_path), quiet=True))
    assert s["exit_code"] == 0 and s["mode"] == "realtime"
    report = inspect_recording(tmp_path / "rt.rrd")
    pids = {n["name"]: n["pid"] for n in report["nodes"]}
    assert sorted(pids) == ["estimator", "mpc", "plant", "wbc"] and pids == s["pids"]
    assert len(set(pids.values())) == 4 and 0 not in pids.values()
    assert all(n["ticks"] > 0 for n in report["nodes"])
    assert s["budgets_met"] == report["budgets_met"]
    assert {"rate_hz", "compute_ms_p99", "deadline_miss_fraction", "tracking_rmse", "fell"} <= set(s)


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
    gt = LoadMpcNode(Config.from_dict({"controller": "ground_truth", "task": "load_sin_w2"}), rng, 70.0)
    assert not gt.adapt and gt.k == pytest.approx([3.0, 0.0])          # 3 sin(4 pi z) N on 1 kg
    monkeypatch.chdir(tmp_path)                                        # models_dir is relative to the cwd
    with pytest.raises(RuntimeError, match="train it first"):
        LoadMpcNode(Config.from_dict({"controller": "offset"}), rng, 70.0)
    from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel

    model = ErrorModel([ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[1.0], prior_mean=[-0.5])],
                       input_names=["load_z"], output_names=["load_acc_z"], method="offset")
    path = tmp_path / scenario_config().string("models_dir") / "offset.json"
    path.parent.mkdir(parents=True)
    model.save(path)
    node = LoadMpcNode(Config.from_dict({"controller": "offset"}), rng, 70.0)
    assert node.adapt and node.k.tolist() == [-0.5]
    wbc = LoadWbcNode(Config.from_dict({"controller": "offset"}), rng, 400.0)
    assert wbc.error_model.method == "offset"


@pytest.mark.slow
def test_lockstep_node_set_adapts_k_like_the_single_process_loop(tmp_path, monkeypatch):
    """An offset model (K0 = 0) on load_constant (-1.6 N on the 1 kg load), 3 s: the estimator's
    error samples and the MPC node's Kalman adapter move K to the single-process loop's value."""
    from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel

    monkeypatch.chdir(tmp_path)
    cfg = scenario_config(STEP)
    model = ErrorModel([ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[1.0])],
                       input_names=["load_z"], output_names=["load_acc_z"], method="offset")
    path = tmp_path / cfg.string("models_dir") / "offset.json"
    path.parent.mkdir(parents=True)
    model.save(path)
    a = run_loop(cfg, "load_constant", model, model.stacked_prior_mean(), True, 3.0)
    opts = RunOptions(controller="offset", mode="lockstep", record=str(tmp_path / "run.rrd"), overrides=STEP,
                      quiet=True)
    _, b = run_process_set(cfg, opts, "load_constant", 3.0, lambda s: None)
    assert b.k[0, 0] == 0.0 and -2.1 < b.k[-1, 0] < -1.2
    assert b.k[-1, 0] == pytest.approx(a.k[-1, 0], abs=0.15)
    late = b.t > 1.0
    assert np.mean(b.y[late]) == pytest.approx(np.mean(a.y[a.t > 1.0]), abs=0.2)   # m/s^2


def test_a_plant_node_below_the_physics_rate_steps_the_physics_to_each_tick():
    """At 400 Hz the node steps the 1 kHz physics to each tick's time: 2 or 3 steps on a 1 ms
    tick grid (0, 2, 5, 7 ms), the floor of the time on an exact 2.5 ms period; the reading is
    stamped with the physics time, and the same torque held over the steps gives the state of
    a 1 kHz node that holds it."""
    params = Config.from_dict({"task": "load_sin_w2", "seed": 1})
    slow = B1Z1PlantNode(params, np.random.default_rng(0), 400.0)
    fast = B1Z1PlantNode(params, np.random.default_rng(0), 1000.0)
    tau = {"tau": _msg(B1Z1_TAU, {"tau": np.full(19, 0.5)}, 0.0)}
    ahead = B1Z1PlantNode(params, np.random.default_rng(0), 400.0)
    for k, (t, physics_t) in enumerate([(0.0, 0.0), (0.002, 0.002), (0.005, 0.005), (0.0075, 0.007)]):
        out = slow.step(t, tau)["sensors"]
        assert slow.plant.time == pytest.approx(physics_t, abs=1e-12)
        # stepped ahead after publishing: the same readings at each tick, the physics at the next
        out_ahead = ahead.step(t, tau)["sensors"]
        for key, value in out.items():
            np.testing.assert_array_equal(out_ahead[key], value)
        ahead.after_publish(t)
        assert ahead.plant.time == pytest.approx(math.floor((t + 0.0025) * 1000 + 1e-9) / 1000, abs=1e-12)
    for i in range(8):
        fast.step(i * 0.001, tau)
    np.testing.assert_array_equal(slow.plant.data.qpos, fast.plant.data.qpos)
