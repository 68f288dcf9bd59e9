"""The ballbot plant as a runtime node: `sim_bridge.plant.Plant` at its rate, torques held.

Params: `task` (a configs/tasks name, default "ballbot_perturbed"), `q0` (8, the initial
Pinocchio state, default home). Reads `tau` (6, N m, plant input order); with no fresh
command the torques are zero (the plant's documented fallback). Publishes `sensors`: the
noisy IMU, encoders and ball odometry, the applied torque and, for evaluation and for
ground-truth-state controllers, the true Pinocchio state (q_pin, v_pin). `tau_integral`
[N m s] is the running integral of the commanded torque since the start, so a slower
subscriber gets the mean torque between two of its readings (for error measurements).
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config
from robot_stack.runtime.messages import Message
from robot_stack.schemas.ballbot import BALLBOT_SENSORS, BALLBOT_TAU
from sim_bridge.plant import Plant


class BallbotPlantNode:
    INPUTS = {"tau": BALLBOT_TAU}
    OUTPUTS = {"sensors": BALLBOT_SENSORS}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.plant = Plant(params.string("task", "ballbot_perturbed"), seed=int(rng.integers(2**31)))
        if abs(self.plant.dt * rate_hz - 1.0) > 1e-9:
            raise ValueError(f"the plant node must run at the physics rate {1.0 / self.plant.dt} Hz, got {rate_hz}")
        q0 = params.get("q0", None, type=list)
        self.plant.reset(q=None if q0 is None else np.asarray(q0, float))
        self.tau = np.zeros(6)
        self.tau_integral = np.zeros(6)
        self._t_last: float | None = None
        self._held = np.zeros(6)
        self._ee_site = self.plant.model.site("end_effector").id

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("tau")
        tau = np.asarray(msg["tau"], float) if msg is not None else np.zeros(6)
        self.tau = tau if np.all(np.isfinite(tau)) else np.zeros(6)
        t_before = self.plant.time
        held = self._held.copy() if self._t_last is not None else np.zeros(6)
        out = self.plant.step(t, {"tau": self.tau})
        self.tau_integral += held * (self.plant.time - t_before)  # the torque held over the steps just taken
        self._t_last = t
        self._held = self.tau.copy()
        s, gt = out["sensors"], out["ground_truth"]
        fields = {k: (s[k] if k in s else gt[k]) for k in BALLBOT_SENSORS.fields if k != "tau_integral"}
        fields["tau_integral"] = self.tau_integral.copy()
        return {"sensors": fields}

    def scalars(self) -> dict[str, float]:
        """True ball position [m], base pitch / roll [rad] and end-effector site position [m, world]."""
        q = self.plant.outputs()["ground_truth"]["q_pin"]
        ee = self.plant.data.site_xpos[self._ee_site]
        return {"ball_x": float(q[0]), "ball_y": float(q[1]), "pitch": float(q[3]), "roll": float(q[4]),
                "ee_x": float(ee[0]), "ee_y": float(ee[1]), "ee_z": float(ee[2])}
