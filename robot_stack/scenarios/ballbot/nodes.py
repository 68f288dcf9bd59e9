"""The ballbot controller as runtime nodes (real time / distributed): MPC at 70 Hz, feedback at 400 Hz.

Each node reads its optional `overrides` param (a `--set`-style list) with the scenario config
into the scenario's settings once, when it starts.

`BallbotMpcNode` (params: `controller` name, `state_source`, `task`, `trajectory`, `overrides`):
reads `sensors`, updates the adapter with one error sample per tick (velocity difference over
the last tick minus the nominal acceleration at the mean torque held over the tick, from the
plant's torque integral), solves one RTI step and publishes the plan. Fallback: no fresh
sensors -> no plan this tick.

`BallbotFeedbackNode`: reads `sensors` and `plan`, publishes `tau` = plan input +
LQR feedback around the interpolated plan (feedback_node.py). Fallbacks: no fresh
sensors -> zero torque; no fresh plan -> LQR about the home posture at the current ball
position.
"""

from __future__ import annotations


import numpy as np

from robot_stack.config import Config
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.mpc.rti_solver import Plan
from robot_stack.runtime.messages import ANY, Message, Schema
from robot_stack.scenarios.ballbot.closed_loop import (Z_INDEX, NominalDynamics, feedback_node, slope_noise_var,
                                                      state_from_sensors, velocity_noise_std)
from robot_stack.scenarios.ballbot.controllers import make_controller
from robot_stack.scenarios.ballbot.scenario import OUT_DIR, SCENARIO
from robot_stack.scenarios.ballbot.trajectories import load_trajectory
from robot_stack.schemas.ballbot import BALLBOT_SENSORS, BALLBOT_TAU
from sim_bridge.tasks import load_task

BALLBOT_PLAN = Schema("ballbot/plan", 1, {"t0": (1,), "dt": (1,), "x": (ANY, 16), "u": (ANY, 6)})


def _state(msg: Message, source: str) -> tuple[np.ndarray, np.ndarray]:
    if source == "ground_truth":
        return np.asarray(msg["q_pin"], float), np.asarray(msg["v_pin"], float)
    return state_from_sensors({k: np.asarray(msg[k]) for k in BALLBOT_SENSORS.fields})


class BallbotMpcNode:
    INPUTS = {"sensors": BALLBOT_SENSORS}
    OUTPUTS = {"plan": BALLBOT_PLAN}
    STAMP_FROM = "sensors"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.settings = SCENARIO.settings(params.get("overrides", [], type=list))
        self.source = params.string("state_source", "ground_truth", choices=("ground_truth", "sensors"))
        task = params.string("task", "ballbot_perturbed")
        # the node's error sample is a two-point velocity difference over one tick
        sigma_v = velocity_noise_std(load_task(task).noise_table(), self.source)
        mvar = slope_noise_var(sigma_v, 2, 1.0 / rate_hz)
        self.controller, nominal = make_controller(self.settings, params.string("controller", "nominal"), task,
                                                   OUT_DIR, measurement_var=mvar)
        self.nominal = NominalDynamics(nominal, BallbotParameters.from_config().ball_radius)
        trajectories = self.settings.trajectories
        self.trajectory = load_trajectory(trajectories, params.string("trajectory", trajectories.test))
        self._prev: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.last_ms = 0.0

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("sensors")
        if msg is None:
            return {}
        q, v = _state(msg, self.source)
        t = float(getattr(msg, "stamp_s", t))  # the time the state was measured (plan x[0])
        tau_int = np.asarray(msg["tau_integral"], float)
        if self._prev is not None and t > self._prev[0]:
            # mean acceleration over the tick minus the nominal one at the mean torque held over it
            # (the nominal acceleration is affine in the torque), averaged over the tick's two ends
            t_prev, q_prev, v_prev, int_prev = self._prev
            dt = t - t_prev
            tau_mean = (tau_int - int_prev) / dt
            a_nom = 0.5 * (self.nominal(q, v, tau_mean) + self.nominal(q_prev, v_prev, tau_mean))
            self.controller.adapt(np.concatenate([q, v])[Z_INDEX], (v - v_prev) / dt - a_nom)
        self._prev = (t, q.copy(), v.copy(), tau_int.copy())
        self.controller.set_targets(t, self.trajectory)
        plan = self.controller.solver.step(np.concatenate([q, v]))
        self.last_ms = plan.total_ms
        return {"plan": {"t0": np.array([t]), "dt": np.array([self.controller.solver.ocp.dt]),
                         "x": plan.x, "u": plan.u}}

    def scalars(self) -> dict[str, float]:
        return {"rti_ms": self.last_ms}


class BallbotFeedbackNode:
    INPUTS = {"sensors": BALLBOT_SENSORS, "plan": BALLBOT_PLAN}
    OUTPUTS = {"tau": BALLBOT_TAU}
    STAMP_FROM = "sensors"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        from robot_stack.models.robots import robot

        settings = SCENARIO.settings(params.get("overrides", [], type=list))
        self.source = params.string("state_source", "ground_truth", choices=("ground_truth", "sensors"))
        radius = BallbotParameters.from_config().ball_radius
        self.node = feedback_node(settings, robot("ballbot"), radius, settings.ocp.T_s / settings.ocp.N)
        self.home = np.concatenate([np.asarray(settings.closed_loop.q0, dtype=float), np.zeros(8)])
        self._seen = None

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("sensors")
        if msg is None:
            return {"tau": {"tau": np.zeros(6)}}
        q, v = _state(msg, self.source)
        x = np.concatenate([q, v])
        plan = inputs.get("plan")
        if plan is not None:
            t0 = float(plan["t0"][0])
            if self._seen != t0:
                self.node.set_plan(t0, Plan(np.array(plan["x"]), np.array(plan["u"]), np.zeros((0, 0)), "ok"))
                self._seen = t0
            return {"tau": {"tau": self.node.step(t, x)}}
        hold = self.home.copy()
        hold[0:2] = q[0:2]
        u = self.node.gain @ (hold - x)
        return {"tau": {"tau": np.clip(u, -self.node.u_max, self.node.u_max)}}
