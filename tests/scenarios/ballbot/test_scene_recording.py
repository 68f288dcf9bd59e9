"""A short lockstep recording of the ballbot node set read back: its bodies at the display
rate against the plant's own ball position, the plans at every MPC tick."""

from __future__ import annotations

import numpy as np

from tests.scenarios.b1_z1.test_scene_recording import _entities, _rows


def test_ballbot_bodies_and_plans(tmp_path):
    from robot_stack.config import repo_configs_dir
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.lockstep import run_lockstep
    from robot_stack.runtime.recording import RecordingSettings

    spec = load_launch_config(repo_configs_dir() / "launch" / "ballbot.toml")
    path = tmp_path / "ballbot.rrd"
    result = run_lockstep(spec, 0.5, str(path))
    assert result.exit_code == 0
    ent = _entities(path)
    rate = RecordingSettings.load().display_rate_hz
    frames = np.arange(round(0.5 * rate)) / rate
    for body in ("ball", "base", "arm_link1", "arm_link2", "arm_link3"):
        t, _ = _rows(ent[f"/scene/robot/truth/{body}"], "Transform3D:translation")
        np.testing.assert_allclose(t, frames, atol=1e-9)
    plant = result.columns["plant"]
    t, ball = _rows(ent["/scene/robot/truth/ball"], "Transform3D:translation")
    at = np.searchsorted(plant["t_s"], t - 1e-12)
    np.testing.assert_allclose([b[0][0] for b in ball], plant["scalar/ball_x"][at], atol=2e-6)
    np.testing.assert_allclose([b[0][1] for b in ball], plant["scalar/ball_y"][at], atol=2e-6)
    mpc = result.columns["mpc"]
    for strip in ("/plans/mpc/ball", "/plans/mpc/ee"):
        t, strips = _rows(ent[strip], "LineStrips3D:strips")
        np.testing.assert_allclose(t, mpc["t_s"], atol=1e-9)
        assert all(len(s[0]) > 2 for s in strips)
    # the last plan's end-effector path starts where the plant's end effector was at the
    # reading it started from (the newest plant tick at or before the MPC tick)
    ee_t, ee = _rows(ent["/plans/mpc/ee"], "LineStrips3D:strips")
    k = np.searchsorted(plant["t_s"], ee_t[-1] + 1e-12) - 1
    ee_plant = np.array([plant[f"scalar/ee_{a}"][k] for a in "xyz"])
    assert np.linalg.norm(np.array(ee[-1][0][0]) - ee_plant) < 0.01
