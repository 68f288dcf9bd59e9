"""The plant node's joint-driver hold: with no new valid torque command for more than
`hold_after_periods` command periods, a joint PD on the configuration measured when the hold
began, at every physics step, clipped to the actuator limits; a new valid command ends it."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.messages import Message
from robot_stack.schemas.b1_z1 import B1Z1_TAU
from sim_bridge.b1_z1_plant_node import B1Z1PlantNode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import standing_feedforward  # noqa: E402

RATE = 400.0
PERIOD = 1.0 / RATE


def _node(**params) -> B1Z1PlantNode:
    return B1Z1PlantNode(Config.from_dict({"task": "b1_z1_stand", "seed": 1, **params}), np.random.default_rng(0), RATE)


def _t(k: int) -> float:
    return (k * round(1e9 / RATE)) * 1e-9


def _cmd(seq: int, t: float, tau) -> dict:
    return {"tau": Message(B1Z1_TAU, seq, t, 0.0, {"tau": np.asarray(tau, float)})}


def _pd(node: B1Z1PlantNode) -> np.ndarray:
    q, v = node.joint_state()
    return np.clip(node.kp * (node.q_hold - q) - node.kd * v, node.tau_min, node.tau_max)


def _tick(node, k, inputs):
    node.step(_t(k), inputs)
    node.after_publish(_t(k))


def test_a_stale_command_starts_the_hold_after_two_periods_with_the_pd_on_the_held_q():
    node = _node()
    tau0 = standing_feedforward(node.plant.outputs()["ground_truth"]["q_pin"])
    for k in range(10):
        _tick(node, k, _cmd(k, _t(k), tau0))
        assert not node.hold_active and np.array_equal(node.tau, tau0)
    # the same message again (the runner hands a not-yet-too-old one every tick): not a new command
    node.step(_t(10), _cmd(9, _t(9), tau0))
    assert not node.hold_active and np.array_equal(node.tau, tau0)   # 1 period without a new one: kept
    node.after_publish(_t(10))
    _tick(node, 11, {})                                               # 2 periods: still kept
    assert not node.hold_active and np.array_equal(node.tau, tau0)
    assert node.scalars()["hold_active"] == 0.0
    q_before = node.joint_state()[0].copy()
    node.step(_t(12), {})                                             # 3 periods > 2: the hold
    assert node.hold_active and node.scalars()["hold_active"] == 1.0 and node.scalars()["hold_ticks"] == 1.0
    np.testing.assert_array_equal(node.q_hold, q_before)
    np.testing.assert_allclose(node.tau, -node.kd * node.joint_state()[1], rtol=0, atol=1e-12)
    # every physics step of the tick starts from the PD at its own state
    seen = []
    latch = node.plant.latch
    node.plant.latch = lambda tau: (seen.append((np.array(tau), _pd(node))), latch(tau))
    node.after_publish(_t(12))
    for k in range(13, 40):
        _tick(node, k, {})
    node.plant.latch = latch
    # one latch per physics step (70 from t = 30 ms to 100 ms) and one per tick's step (27)
    assert len(seen) == round((_t(40) - _t(12)) / node.plant.dt) + 27
    for tau, want in seen:
        np.testing.assert_allclose(tau, want, rtol=0, atol=1e-12)
    assert np.any(np.abs(node.q_hold - node.joint_state()[0]) > 0)    # the PD acts on a moving q
    node.step(_t(40), {})
    np.testing.assert_allclose(node.tau, _pd(node), rtol=0, atol=1e-12)
    assert node.scalars()["hold_ticks"] == 29.0
    node.after_publish(_t(40))
    # a new valid command ends the hold and is applied as it is
    _tick(node, 41, _cmd(100, _t(41), tau0))
    assert not node.hold_active and np.array_equal(node.tau, tau0)
    assert node.scalars()["hold_ticks"] == 29.0


def test_nan_commands_count_as_none_and_the_hold_follows():
    node = _node()
    tau0 = standing_feedforward(node.plant.outputs()["ground_truth"]["q_pin"])
    _tick(node, 0, _cmd(0, 0.0, tau0))
    bad = tau0.copy()
    bad[4] = np.nan
    for k in (1, 2):
        _tick(node, k, _cmd(k, _t(k), bad))
        assert not node.hold_active and np.array_equal(node.tau, tau0)   # the last valid torque stays
    inf = tau0.copy()
    inf[0] = np.inf
    node.step(_t(3), _cmd(3, _t(3), inf))
    assert node.hold_active
    np.testing.assert_allclose(node.tau, _pd(node), rtol=0, atol=1e-12)
    assert node.scalars()["rejected_commands"] == 3.0


def test_no_command_at_all_holds_the_start_posture():
    node = _node()
    q0 = node.joint_state()[0].copy()
    for k in range(3):
        _tick(node, k, {})
        assert not node.hold_active and np.array_equal(node.tau, np.zeros(19))
    node.step(_t(3), {})
    assert node.hold_active
    np.testing.assert_allclose(node.q_hold, node.joint_state()[0], rtol=0, atol=0)
    assert np.abs(node.q_hold - q0).max() < 0.05   # three periods of zero torque: the robot barely moved


def test_hold_torques_are_clipped_to_the_actuator_limits():
    node = _node(kp_leg=1e6, kd_leg=0.0, kp_arm=1e5, kd_arm=0.0, hold_after_periods=0)
    _tick(node, 0, {})
    node.step(_t(1), {})
    assert node.hold_active
    node.q_hold = node.q_hold + 0.1
    tau = node.hold_torque()
    np.testing.assert_array_equal(tau, node.tau_max)
    lim = node.plant.model.actuator_ctrlrange[node.plant._actuator_ids]
    np.testing.assert_array_equal(node.tau_max, lim[:, 1])
    assert node.tau_max[2] == 140.0 and node.tau_max[13] == 60.0


def test_gains_per_group_or_per_joint_and_their_errors():
    node = _node(kp_leg=list(range(12)), kd_arm=[0.1] * 7, hold_after_periods=3, command_period_s=0.001)
    np.testing.assert_array_equal(node.kp[:12], np.arange(12.0))
    np.testing.assert_array_equal(node.kp[12:], np.full(7, 300.0))
    np.testing.assert_array_equal(node.kd[:12], np.full(12, 40.0))
    np.testing.assert_array_equal(node.kd[12:], np.full(7, 0.1))
    assert node.hold_after_s == pytest.approx(0.003)
    with pytest.raises(ConfigError, match="kp_arm"):
        _node(kp_arm=[1.0] * 6)
    with pytest.raises(ConfigError, match="kd_leg"):
        _node(kd_leg=-1.0)
    with pytest.raises(ConfigError, match="hold_after_periods"):
        _node(hold_after_periods=-1)


def test_the_default_hold_keeps_the_b1_standing_and_the_arm_still():
    """1 s on a standing PD with gravity feedforward, then no command for 4 s: the hold begins
    with the gravity torques gone; the base sinks by less than 1 cm, the arm moves < 0.02 rad,
    nothing but the feet touches the floor."""
    from sim_bridge.standing_pd import standing_pd

    node = _node()
    ff = standing_feedforward(node.plant.outputs()["ground_truth"]["q_pin"])
    control = standing_pd(node.plant, ff)
    fields = None
    z, arm, contact = [], [], []
    for k in range(int(5 * RATE)):
        inputs = _cmd(k, _t(k), control(fields)) if fields is not None and k < RATE else {}
        fields = node.step(_t(k), inputs)["sensors"]
        node.after_publish(_t(k))
        s = node.scalars()
        z.append(s["base_z"])
        arm.append(fields["q_pin"][7 + 12:].copy())
        contact.append(s["body_contact"])
    z, arm = np.array(z), np.array(arm)
    start = int(RATE) + 2   # the first hold tick
    assert node.scalars()["hold_ticks"] == len(z) - start
    drop = z[start] - z[start:].min()
    assert 0.0 < drop < 0.01
    assert np.abs(arm[start:] - arm[start]).max() < 0.02
    assert not any(contact) and np.all(np.abs(fields["v_pin"]) < 1e-2)   # at rest at the end
