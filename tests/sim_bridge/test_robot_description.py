"""The generated B1 + Z1 MJCF: cached by content, and the one file both simulators read."""

import mujoco
import numpy as np
import pinocchio as pin

from robot_stack.config import Config
from robot_stack.models.b1_z1_description import b1_z1_mjcf_path, robot_config


def test_cache_is_keyed_by_the_config_and_both_loaders_agree(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    cfg = robot_config("b1_z1")
    default = b1_z1_mjcf_path(cfg)
    assert default.parent == tmp_path / "robots" and default.is_file()
    assert b1_z1_mjcf_path(cfg) == default  # reused

    data = cfg.to_dict()
    data["tool_point"]["pos"] = [0.10, 0.01, -0.02]
    moved = b1_z1_mjcf_path(Config(data, cfg.source, cfg.path))
    assert moved != default and moved.is_file()

    m = mujoco.MjModel.from_xml_path(str(moved))
    d = mujoco.MjData(m)
    pm = pin.buildModelFromMJCF(str(moved))
    pd = pm.createData()
    q = pin.randomConfiguration(pm, -np.ones(pm.nq), np.ones(pm.nq))
    d.qpos[:] = np.concatenate([q[0:3], q[[6, 3, 4, 5]], q[7:]])  # same file order: only the quaternion differs
    mujoco.mj_kinematics(m, d)
    pin.framesForwardKinematics(pm, pd, q)
    np.testing.assert_allclose(d.site("tool_point").xpos, pd.oMf[pm.getFrameId("tool_point")].translation, atol=1e-12)
    # the tool point sits where the config says, in the gripperStator frame
    stator = pd.oMf[pm.getFrameId("gripperStator", pin.FrameType.BODY)]
    np.testing.assert_allclose(stator.actInv(pd.oMf[pm.getFrameId("tool_point")].translation), [0.10, 0.01, -0.02],
                               atol=1e-12)
