"""The manipulation scenarios' node sets (process_set.py): the run's assignments reach every node,
the node set in the runtime's lockstep gives the single-process loop (load and door), and the
load's node set runs as four processes in real time."""

import numpy as np
import pytest

from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.scenarios import RunOptions, scenario
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1.process_set import launch_overrides, run_process_set
from robot_stack.scenarios.b1_z1_door import door_object
from robot_stack.scenarios.b1_z1_load import load_object

STEP = ["closed_loop.height_reference=[[0.0, 0.0], [0.3, 0.10]]"]
LOAD, DOOR = scenario("b1_z1_load"), scenario("b1_z1_door")


def _quiet(s: str) -> None:
    pass


def test_run_overrides_reach_every_controller_node():
    settings = LOAD.settings(['closed_loop.state_source="estimator"'])
    sets = launch_overrides("b1_z1_load", settings.closed_loop.state_source, "ground_truth", "load_constant", 3, STEP)
    spec = load_launch_config(LOAD.launch_path, sets)
    # the plant gets the scenario and its overrides too (its object's plant overrides)
    assert spec.node("plant").params == {"scenario": "b1_z1_load", "task": "load_constant", "seed": 3,
                                         "overrides": STEP}
    assert spec.node("estimator").params["state_source"] == "estimator"
    for name in ("estimator", "mpc", "wbc"):
        p = spec.node(name).params
        assert (p["scenario"], p["controller"], p["task"], p["overrides"]) == \
            ("b1_z1_load", "ground_truth", "load_constant", STEP)
    assert spec.seed == 3


def _loop_and_node_set(tmp_path, overrides: list[str], duration_s: float):
    """(the ManipulationLoop's LoopLog, the node set's fields, its LoopLog) of the nominal MPC on
    load_sin_w2 with `overrides`, the node set in lockstep recorded to tmp_path/run.rrd."""
    settings = LOAD.settings(overrides)
    nominal = Controller("nominal", *nominal_model(load_object.INPUT_NAMES, load_object.OUTPUT_NAMES), adapt=False)
    a = ManipulationLoop(settings, load_object.LoadObject, "load_sin_w2", nominal).run(duration_s)
    opts = RunOptions(controller="nominal", mode="lockstep", record=str(tmp_path / "run.rrd"), overrides=overrides,
                      quiet=True)
    fields, b = run_process_set(LOAD, settings, opts, "load_sin_w2", duration_s, _quiet)
    return a, fields, b


def test_lockstep_node_set_gives_the_single_process_loop(tmp_path):
    """The launch config in the runtime's in-process lockstep vs the ManipulationLoop, 2.5 s,
    nominal MPC, 10 cm step at 0.3 s. They differ by the node set's 400 Hz exchange (the
    plant's readings every 2.5 ms instead of 1 ms, the WBC's torque applied from the plant's
    next tick: 2-3 ms of command delay instead of 1) and by the sensor noise draws, nothing
    else: measured load positions agree to a few mm (the load sensor noise), the end points
    to 3 mm, the robot stands in both."""
    a, fields, b = _loop_and_node_set(tmp_path, STEP, 2.5)
    assert fields["exit_code"] == 0 and len(set(fields["pids"].values())) == 1   # one process
    assert abs(b.t_s.size - a.t_s.size) <= 1 and b.t_s[0] == 0.0
    for axis in range(3):
        d = np.interp(a.t_s, b.t_s, b.object_q[:, axis]) - a.object_q[:, axis]
        assert np.sqrt(np.mean(d ** 2)) < 0.004 and np.abs(d).max() < 0.01
    assert b.object_q[-1, 2] == pytest.approx(a.object_q[-1, 2], abs=0.003)
    np.testing.assert_allclose(b.object_ref[-1, 0:3], a.object_ref[-1, 0:3], atol=1e-12)    # same reference
    assert b.object_q[-1, 2] - b.object_q[0, 2] > 0.07                            # the load tracks the step
    assert np.abs(b.base_height_m - b.base_height0_m).max() < 0.005               # the robot stands
    # one posture-hold tick: the WBC's first (at 0.4 ms) comes before the MPC's first plan (0.9 ms)
    assert b.wbc_fallback_ticks <= 1 and all(s == "ok" for s in b.statuses)
    df = np.interp(a.t_s, b.t_s, b.f_ee_plan_n[:, 2]) - a.f_ee_plan_n[:, 2]
    assert np.sqrt(np.mean(df ** 2)) < 1.0                                        # N, of a 7-18 N range


def test_door_lockstep_node_set_gives_the_single_process_loop(tmp_path):
    """The door's launch config in the runtime's in-process lockstep vs the ManipulationLoop, 2 s
    of the opening ramp, nominal MPC. They differ by the node set's 400 Hz exchange (readings
    every 2.5 ms, 2-3 ms of command delay) and the sensor noise draws: the true door angles
    agree to a fraction of a degree, and both open the door with the robot standing."""
    settings = DOOR.settings()
    nominal = Controller("nominal", *nominal_model(door_object.INPUT_NAMES, door_object.OUTPUT_NAMES), adapt=False)
    a = ManipulationLoop(settings, door_object.DoorObject, "door_friction_2p5kg", nominal).run(2.0)
    opts = RunOptions(controller="nominal", mode="lockstep", record=str(tmp_path / "run.rrd"), quiet=True)
    fields, b = run_process_set(DOOR, settings, opts, "door_friction_2p5kg", 2.0, _quiet)
    assert fields["exit_code"] == 0 and len(set(fields["pids"].values())) == 1   # one process
    assert abs(b.t_s.size - a.t_s.size) <= 1 and b.t_s[0] == 0.0
    d = np.degrees(np.interp(a.t_s, b.t_s, b.object_q_true[:, 0]) - a.object_q_true[:, 0])
    assert np.sqrt(np.mean(d ** 2)) < 0.15 and np.abs(d).max() < 0.3      # deg (measured 0.04, 0.08)
    np.testing.assert_allclose(np.interp(a.t_s[5:], b.t_s, b.object_ref[:, 0]), a.object_ref[5:, 0], atol=0.005)
    assert np.degrees(b.object_q_true[-1, 0]) > 10.0                           # the door opens
    assert np.abs(b.base_height_m - b.base_height0_m).max() < 0.005           # the robot stands
    # one posture-hold tick: the WBC's first (at 0.4 ms) comes before the MPC's first plan (0.9 ms)
    assert b.wbc_fallback_ticks <= 1 and all(s == "ok" for s in b.statuses)
    assert b.z.shape == (b.t_s.size, 2)                                        # z = (alpha, alpha_dot)


@pytest.mark.slow
def test_realtime_process_set_has_four_processes(tmp_path):
    """Four processes on the wall clock (bounded: 2 s plus start-up), judged from the recording.
    Slow: it starts SCHED_FIFO processes. Nothing here depends on timing (on a saturated
    machine the robot may even fall: README, Known limits)."""
    from robot_stack.runtime.inspect_recording import inspect_recording

    s = LOAD.run(RunOptions(controller="nominal", mode="realtime", duration_s=2.0, record=str(tmp_path / "rt.rrd"),
                            plots=str(tmp_path), quiet=True)).summary
    assert s["exit_code"] == 0 and s["mode"] == "realtime"
    report = inspect_recording(tmp_path / "rt.rrd")
    pids = {n["name"]: n["pid"] for n in report["nodes"]}
    assert sorted(pids) == ["estimator", "mpc", "plant", "wbc"] and pids == s["pids"]
    assert len(set(pids.values())) == 4 and 0 not in pids.values()
    assert all(n["ticks"] > 0 for n in report["nodes"])
    assert s["budgets_met"] == report["budgets_met"]
    assert {"rate_hz", "compute_ms_p99", "deadline_miss_fraction", "tracking_rmse", "fell"} <= set(s)


@pytest.mark.slow
def test_lockstep_node_set_adapts_k_like_the_single_process_loop(tmp_path, monkeypatch):
    """An offset model (K0 = 0) on load_constant (-1.6 N on the 1 kg load), 3 s: the estimator's
    error samples and the MPC node's Kalman adapter move K to the single-process loop's value."""
    from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel

    monkeypatch.chdir(tmp_path)
    settings = LOAD.settings(STEP)
    model = ErrorModel([ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[1.0])],
                       input_names=["load_z"], output_names=["load_acc_z"], method="offset")
    from robot_stack.scenarios.b1_z1.controllers import model_path

    path = model_path(settings, tmp_path, "offset")
    path.parent.mkdir(parents=True)
    model.save(path)
    offset = Controller("offset", model, model.stacked_prior_mean(), adapt=True)
    a = ManipulationLoop(settings, load_object.LoadObject, "load_constant", offset).run(3.0)
    opts = RunOptions(controller="offset", mode="lockstep", record=str(tmp_path / "run.rrd"), overrides=STEP,
                      quiet=True)
    _, b = run_process_set(LOAD, settings, opts, "load_constant", 3.0, _quiet)
    assert b.k[0, 0] == 0.0 and -2.1 < b.k[-1, 0] < -1.2
    assert b.k[-1, 0] == pytest.approx(a.k[-1, 0], abs=0.15)
    late = b.t_s > 1.0
    assert np.mean(b.y[late]) == pytest.approx(np.mean(a.y[a.t_s > 1.0]), abs=0.2)   # m/s^2


def test_lockstep_node_set_trots_like_the_single_process_loop(tmp_path):
    """[walking] gait = trot through the node set (every node builds the schedule from the same
    settings; the plan carries the footholds): 3 s, the gait from 1.5 s. The WBC's plans have
    two stance feet half the time after the start (the trot's diagonal pairs), the robot stands
    on its reference in both, and the loads agree as when standing (to a few mm)."""
    from robot_stack.runtime.inspect_recording import read_recording

    a, fields, b = _loop_and_node_set(tmp_path, [*STEP, 'walking.gait="trot"'], 3.0)
    assert fields["exit_code"] == 0
    stance = np.asarray(read_recording(tmp_path / "run.rrd").scalars["/nodes/wbc/scalars/stance_feet"]["value"])
    assert set(np.unique(stance)) == {2.0, 4.0} and 0.3 < np.mean(stance == 2.0) < 0.6
    assert a.gait is not None and np.mean(a.gait.block("stance").sum(axis=1) == 2) > 0.3
    assert np.abs(b.base_height_m - b.base_height0_m).max() < 0.01 and not b.fell
    for axis in range(3):
        d = np.interp(a.t_s, b.t_s, b.object_q[:, axis]) - a.object_q[:, axis]
        assert np.sqrt(np.mean(d ** 2)) < 0.006
