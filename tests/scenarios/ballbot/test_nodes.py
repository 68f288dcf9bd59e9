"""The ballbot's runtime nodes stepped by hand on simulated time: they balance the plant."""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.scenarios.ballbot.closed_loop import tilt_deg
from robot_stack.scenarios.ballbot.nodes import BallbotFeedbackNode, BallbotMpcNode
from sim_bridge.ballbot_plant_node import BallbotPlantNode

LAUNCH = repo_configs_dir() / "launch" / "ballbot.toml"


def _params(name: str) -> Config:
    return Config.load(LAUNCH).table("nodes").table(name).table("params")


def test_nodes_balance_the_plant_in_hand_stepped_lockstep():
    rng = np.random.default_rng(0)
    plant = BallbotPlantNode(_params("plant"), rng, 1000.0)
    mpc = BallbotMpcNode(_params("mpc"), rng, 70.0)
    ctrl = BallbotFeedbackNode(_params("controller"), rng, 400.0)
    tau, plan, tilts = None, None, []
    for i in range(2000):
        t = i * 1e-3
        sensors = plant.step(t, {} if tau is None else {"tau": tau})["sensors"]
        tilts.append(tilt_deg(sensors["q_pin"]))
        if i % 14 == 0:
            plan = mpc.step(t, {"sensors": sensors}).get("plan", plan)
        if i % 5 in (0, 2):  # 400 Hz on the 1 ms grid: ticks at 0, 2, 5, 7, 10, ... ms
            inputs = {"sensors": sensors} if plan is None else {"sensors": sensors, "plan": plan}
            tau = ctrl.step(t, inputs)["tau"]
    assert max(tilts) < 10.0
    assert tilts[-1] < 5.0


def test_feedback_node_fallbacks():
    rng = np.random.default_rng(0)
    ctrl = BallbotFeedbackNode(_params("controller"), rng, 400.0)
    np.testing.assert_array_equal(ctrl.step(0.0, {})["tau"]["tau"], np.zeros(6))  # no sensors: zero torque
    plant = BallbotPlantNode(_params("plant"), rng, 1000.0)
    sensors = plant.step(0.0, {})["sensors"]
    tau = ctrl.step(0.0, {"sensors": sensors})["tau"]["tau"]  # no plan: LQR hold about home, finite and bounded
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= ctrl.node.u_max)


def test_launch_config_is_valid():
    spec = load_launch_config(LAUNCH)
    assert sorted(n.name for n in spec.nodes) == ["controller", "mpc", "plant"]


def test_plant_node_integrates_the_held_torque():
    plant = BallbotPlantNode(_params("plant"), np.random.default_rng(0), 1000.0)
    plant.step(0.0, {})
    tau = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    for i in range(1, 11):  # tau latched at 0..9 ms, held over 10 steps of 1 ms
        out = plant.step((i - 1) * 1e-3, {"tau": {"tau": tau}})
    out = plant.step(10e-3, {"tau": {"tau": np.zeros(6)}})
    np.testing.assert_allclose(out["sensors"]["tau_integral"], tau * 10e-3, atol=1e-12)
