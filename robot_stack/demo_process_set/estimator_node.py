"""State estimator: a steady-state Kalman filter on the cart-pole linearised about upright.

Params: `model` (cart-pole TOML), `process_noise_std` [x, theta, xdot, thetadot] per step.
The measurement noise comes from the model file's `sensors` table. Reads `measurement`
and `force` (the last command, for the prediction); publishes `estimate`. Fallbacks:
no fresh measurement -> predict only; no fresh force -> predict with zero force.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from robot_stack.config import Config
from robot_stack.demo_process_set.cartpole_dynamics import discretise, linearise_upright, load_cartpole_params
from robot_stack.demo_process_set.messages import STATE_ESTIMATE
from robot_stack.runtime.messages import Message
from robot_stack.schemas.cartpole import FORCE_COMMAND, MEASUREMENT


class CartPoleEstimator:
    INPUTS = {"measurement": MEASUREMENT, "force": FORCE_COMMAND}
    OUTPUTS = {"estimate": STATE_ESTIMATE}
    STAMP_FROM = "measurement"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        p, model_cfg = load_cartpole_params(params.string("model"))
        dt = 1.0 / rate_hz
        a, b = linearise_upright(p)
        self.ad, self.bd = discretise(a, b, dt)
        self.c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
        q = np.diag(np.square(params.vector("process_noise_std", length=4)))
        sensors = model_cfg.table("sensors")
        r = np.diag(np.square([sensors.positive("position_noise_std"), sensors.positive("angle_noise_std")]))
        s = scipy.linalg.solve_discrete_are(self.ad.T, self.c.T, q, r)
        self.gain = s @ self.c.T @ np.linalg.inv(self.c @ s @ self.c.T + r)
        self.x_hat = np.zeros(4)
        self._initialised = False

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        y_msg, f_msg = inputs.get("measurement"), inputs.get("force")
        force = float(f_msg["force"][0]) if f_msg is not None else 0.0
        if not self._initialised:
            if y_msg is None:
                return {}
            self.x_hat[:2] = y_msg["y"]
            self._initialised = True
            return {"estimate": {"x_hat": self.x_hat}}
        self.x_hat = self.ad @ self.x_hat + self.bd[:, 0] * force
        if y_msg is not None:
            self.x_hat = self.x_hat + self.gain @ (y_msg["y"] - self.c @ self.x_hat)
        return {"estimate": {"x_hat": self.x_hat}}

    def scalars(self) -> dict[str, float]:
        return {"x_hat": float(self.x_hat[0]), "theta_hat": float(self.x_hat[1])}
