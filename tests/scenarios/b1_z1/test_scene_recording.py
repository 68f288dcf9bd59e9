"""A short lockstep recording of the door node set read back: the 3D scene at the display
rate against the plant's own values, the plans at every MPC tick, K, and the file's health."""

from __future__ import annotations

import re
import subprocess
from collections import defaultdict

import numpy as np
import pytest

DURATION_S = 0.5


def _entities(path) -> dict[str, dict[str, list]]:
    """Entity path -> column name -> values over all its rows (timelines as int ns)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        cols = out[str(chunk.entity_path)]
        names = batch.schema.names
        for name in names:
            if ":" not in name:
                continue
            values = batch.column(name).to_pylist()
            cols[name] += values
            n = len(values)
            cols[f"{name}@sim_time"] += (batch.column("sim_time").cast(pa.int64()).to_pylist() if "sim_time" in names
                                         else [None] * n)
    return out


def _rows(cols: dict[str, list], component: str) -> tuple[np.ndarray, list]:
    """(sim_time [s], values) of the non-static rows holding `component`, by time."""
    pairs = sorted((t, v) for t, v in zip(cols[f"{component}@sim_time"], cols[component])
                   if t is not None and v is not None)
    return np.array([t for t, _ in pairs]) * 1e-9, [v for _, v in pairs]


@pytest.fixture(scope="module")
def door_run(tmp_path_factory):
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.lockstep import run_lockstep
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1.process_set import launch_overrides

    sc = scenario("b1_z1_door")
    settings = sc.settings()
    sets = launch_overrides(sc.name, "estimator", "nominal", settings.default_task, 0, [])
    spec = load_launch_config(sc.launch_path, sets)
    path = tmp_path_factory.mktemp("scene") / "door.rrd"
    result = run_lockstep(spec, DURATION_S, str(path))
    assert result.exit_code == 0
    return path, result, _entities(path)


def test_every_link_is_posed_at_the_display_rate(door_run):
    from robot_stack.models.b1_z1_description import (
        example_robot_data_dir,
        robot_config,
    )
    from robot_stack.models.visual_meshes import urdf_geometry
    from robot_stack.runtime.recording import RecordingSettings

    _, result, ent = door_run
    rate = RecordingSettings.load().display_rate_hz
    frames = np.arange(round(DURATION_S * rate)) / rate
    model = result.nodes["plant"].plant.model
    bodies = {model.body(i).name for i in range(model.nbody)}
    robots = example_robot_data_dir()
    links = [link for link in urdf_geometry(robots / robot_config("b1_z1").string("urdf"), robots) if link in bodies]
    assert len(links) >= 30 and {"trunk", "FR_calf", "link06", "gripperMover"} <= set(links)
    for copy in ("truth", "estimate"):
        for link in links:
            t, _ = _rows(ent[f"/scene/robot/{copy}/{link}"], "Transform3D:translation")
            assert t.size == frames.size, (copy, link)
            if copy == "truth":
                np.testing.assert_allclose(t, frames, atol=1e-9)
            else:   # the estimator ticks 0.1 ms after the plant: its first tick at or after each instant
                assert np.all((t >= frames - 1e-9) & (t < frames + 1e-3))
    # The base link's height against the plant's true base height at the same ticks (float32 in Rerun).
    plant = result.columns["plant"]
    t, base = _rows(ent["/scene/robot/truth/base"], "Transform3D:translation")
    at = np.searchsorted(plant["t_s"], t - 1e-12)
    np.testing.assert_allclose([b[0][2] for b in base], plant["scalar/base_z"][at], atol=2e-6)


def test_door_angle_is_the_plants_at_each_frame(door_run):
    _, result, ent = door_run
    plant = result.columns["plant"]
    t, angle = _rows(ent["/scene/objects/door/door_hinge/angle_rad"], "Scalars:scalars")
    assert t.size == 20
    at = np.searchsorted(plant["t_s"], t - 1e-12)
    np.testing.assert_allclose(plant["t_s"][at], t, atol=1e-9)
    truth = plant["scalar/object_0"][at]
    assert np.ptp(truth) > 1e-4   # the door moves: a frame off by a tick would show
    np.testing.assert_allclose([a[0] for a in angle], truth, rtol=0, atol=1e-9)
    # The panel's pose says the same (Rerun stores rotations as float32).
    model = result.nodes["plant"].plant.model
    axis = model.jnt_axis[model.joint("door_hinge").id]
    tq, quat = _rows(ent["/scene/objects/door"], "Transform3D:quaternion")
    q = np.array([v[0] for v in quat])   # xyzw
    from_pose = 2.0 * np.arctan2(q[:, :3] @ axis, q[:, 3])
    np.testing.assert_allclose(tq, t, atol=1e-9)
    np.testing.assert_allclose(from_pose, truth, atol=1e-5)


def test_forces_and_contacts(door_run):
    _, result, ent = door_run
    model = result.nodes["plant"].plant.model
    robot_mass = float(model.body_subtreemass[model.body("base").id])
    _, vectors = _rows(ent["/scene/forces/feet"], "Arrows3D:vectors")
    from robot_stack.scenarios.b1_z1.scene_recording import FOOT_FORCE_M_PER_N

    lift = np.array([np.sum(np.array(v)[:, 2]) for v in vectors]) / FOOT_FORCE_M_PER_N
    g = -model.opt.gravity[2]
    np.testing.assert_allclose(lift[5:], robot_mass * g, rtol=0.2)   # standing: the ground carries the robot
    for foot in ("FR", "FL", "RR", "RL"):
        t, state = _rows(ent[f"/scene/contacts/{foot}"], "Scalars:scalars")
        assert t.size == 20 and all(s[0] == 1.0 for s in state[5:])


def test_plans_and_k_at_every_mpc_tick(door_run):
    _, result, ent = door_run
    mpc = result.columns["mpc"]
    ticks = mpc["t_s"][np.isfinite(mpc["scalar/plan_ok"])]
    assert ticks.size == int(np.ceil(DURATION_S * 70.0))
    for strip in ("/plans/mpc/base", "/plans/mpc/object"):
        t, strips = _rows(ent[strip], "LineStrips3D:strips")
        np.testing.assert_allclose(t, ticks, atol=1e-9)
        assert all(len(s[0]) > 2 for s in strips)
    # the planned handle path starts at the door's handle, which the gripper holds
    _, strips = _rows(ent["/plans/mpc/object"], "LineStrips3D:strips")
    _, origins = _rows(ent["/scene/forces/ee"], "Arrows3D:origins")
    assert np.linalg.norm(np.array(strips[-1][0][0]) - np.array(origins[-1][0])) < 0.03
    t, k = _rows(ent["/learning/k/k_0"], "Scalars:scalars")
    np.testing.assert_allclose(t, ticks, atol=1e-9)
    np.testing.assert_array_equal([v[0] for v in k], mpc["scalar/k_0"][np.isfinite(mpc["scalar/plan_ok"])])
    for name in ("measured", "predicted"):
        assert _rows(ent[f"/learning/error/{name}"], "Scalars:scalars")[0].size == ticks.size


def test_wbc_targets_and_inspect(door_run):
    from robot_stack.runtime.inspect_recording import inspect_recording

    path, result, ent = door_run
    # the WBC's first tick (0.4 ms) has no plan yet: its frames start at the second instant
    t = _rows(ent["/plans/wbc/ee_target"], "Points3D:positions")[0]
    assert t.size == 19
    np.testing.assert_allclose(t - np.arange(1, 20) / 40.0, 0.0004, atol=1e-9)
    report = inspect_recording(path)
    assert {n["name"]: n["ticks"] for n in report["nodes"]} == {
        name: int(c["ticks"]) for name, c in result.counters.items()}


def test_rerun_verifies_the_file_and_finds_no_excess_chunks(door_run):
    from robot_stack.runtime.recording import rerun_cli

    path, _, _ = door_run
    cli = rerun_cli()
    if cli is None:
        pytest.skip("no rerun CLI beside this Python or on PATH (rerun-sdk ships it)")
    verify = subprocess.run([cli, "rrd", "verify", str(path)], check=False, capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    stats = subprocess.run([cli, "rrd", "stats", str(path)], check=False, capture_output=True, text=True, timeout=120)
    assert stats.returncode == 0, stats.stderr
    excess = re.search(r"excess:\s+(\d+) chunks", stats.stdout)
    assert excess is not None and int(excess.group(1)) == 0, stats.stdout[-600:]
    # the default blueprint is in the file (a store of its own, beside the recording)
    printed = subprocess.run([cli, "rrd", "print", "-vvv", str(path)], check=False, capture_output=True, text=True, timeout=120)
    for view in ("scene (truth grey", "error model: measured", "compute [ms]"):
        assert view in printed.stdout, view
