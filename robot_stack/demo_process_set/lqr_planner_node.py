"""The demo's planner: an LQR with the MPC node's interface (reads the estimate, publishes a plan).

Params: `model`, `horizon_s`, `plan_dt`, `q_diag` (4), `r` (state / input weights),
`setpoint_amplitude` (m) and `setpoint_period_s`: the cart target is a square wave
+A / -A. The plan is the closed-loop prediction of the discretised linear model under the
discrete LQR gain, with the force clipped to the actuator limit; it also carries the
continuous-time LQR gain for the tracker. Swapping in the MPC means a node class with
the same ports (`estimate` -> `plan`) in the launch config. Fallback: no fresh estimate
-> no plan this tick (the tracker falls back on its own gain after the plan's max age).
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config
from robot_stack.demo_process_set.cartpole_dynamics import (discretise, linearise_upright, load_cartpole_params,
                                                             lqr_continuous, lqr_discrete)
from robot_stack.demo_process_set.messages import PLAN, STATE_ESTIMATE
from robot_stack.runtime.messages import Message


class CartPoleLqrPlanner:
    INPUTS = {"estimate": STATE_ESTIMATE}
    OUTPUTS = {"plan": PLAN}
    STAMP_FROM = "estimate"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        p, _ = load_cartpole_params(params.string("model"))
        self.force_max = p.force_max
        self.dt = params.positive("plan_dt")
        self.n = max(1, int(round(params.positive("horizon_s") / self.dt)))
        q = np.diag(params.vector("q_diag", length=4))
        r = np.array([[params.positive("r")]])
        a, b = linearise_upright(p)
        self.ad, self.bd = discretise(a, b, self.dt)
        self.k_discrete = lqr_discrete(self.ad, self.bd, q, r)
        self.k_continuous = lqr_continuous(a, b, q, r)
        self.amplitude = params.number("setpoint_amplitude")
        self.setpoint_period = params.positive("setpoint_period_s")
        self.x_ref = np.zeros((self.n + 1, 4))
        self.u_ref = np.zeros((self.n, 1))
        self.target = 0.0

    def setpoint(self, t: float) -> float:
        """Cart target (m) at time t: +A for the first half of each period, -A for the second."""
        phase = (t % self.setpoint_period) / self.setpoint_period
        return self.amplitude if phase < 0.5 else -self.amplitude

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        est = inputs.get("estimate")
        if est is None:
            return {}
        self.target = self.setpoint(t)
        goal = np.array([self.target, 0.0, 0.0, 0.0])
        x = np.array(est["x_hat"], dtype=float)
        self.x_ref[0] = x
        for k in range(self.n):
            u = float(np.clip(-self.k_discrete[0] @ (x - goal), -self.force_max, self.force_max))
            self.u_ref[k, 0] = u
            x = self.ad @ x + self.bd[:, 0] * u
            self.x_ref[k + 1] = x
        return {"plan": {"t0": np.array([est.stamp_s]), "dt": np.array([self.dt]), "x_ref": self.x_ref,
                         "u_ref": self.u_ref, "K": self.k_continuous}}

    def scalars(self) -> dict[str, float]:
        return {"target": self.target}
