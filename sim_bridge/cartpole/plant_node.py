"""The cart-pole plant node: MuJoCo integration and noisy encoders.

Params: `model` (cart-pole TOML, relative to configs/). Reads `force` (N); publishes
`measurement` y = [x, theta] + white noise. Fallback: with no fresh force command the
actuator gets zero force. The plant integrates the time elapsed since its last tick, so a
late tick in real time catches up instead of slowing physics down.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.runtime.messages import Message
from robot_stack.schemas.cartpole import FORCE_COMMAND, MEASUREMENT
from sim_bridge.cartpole.model import CartPoleParams, build_cartpole_model


class CartPolePlant:
    INPUTS = {"force": FORCE_COMMAND}
    OUTPUTS = {"measurement": MEASUREMENT}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        path = Path(params.string("model"))
        cfg = Config.load(path if path.is_absolute() else repo_configs_dir() / path)
        self.params = CartPoleParams.from_config(cfg)
        sim, sensors = cfg.table("sim"), cfg.table("sensors")
        self.timestep = sim.positive("timestep")
        if self.timestep > 1.0 / rate_hz + 1e-12:
            raise ConfigError(f"{cfg.source}: key 'sim.timestep' ({self.timestep} s) is longer than the plant "
                              f"period 1/{rate_hz} s")
        self.model = build_cartpole_model(self.params, self.timestep)
        self.data = mujoco.MjData(self.model)
        x0 = sim.vector("initial_state", length=4)
        self.data.qpos[:] = x0[:2]
        self.data.qvel[:] = x0[2:]
        mujoco.mj_forward(self.model, self.data)
        self.noise_std = np.array([sensors.number("position_noise_std", min=0.0),
                                   sensors.number("angle_noise_std", min=0.0)])
        self.rng = rng
        self.t = 0.0
        self.force = 0.0
        self._y = np.zeros(2)

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("force")
        force = float(msg["force"][0]) if msg is not None else 0.0
        if not np.isfinite(force):
            force = 0.0
        self.force = force
        self.data.ctrl[0] = force
        n_steps = int(round((t - self.t) / self.timestep))
        for _ in range(max(n_steps, 0)):
            mujoco.mj_step(self.model, self.data)
        self.t += n_steps * self.timestep
        self._y[0] = self.data.qpos[0]
        self._y[1] = self.data.qpos[1]
        self._y += self.noise_std * self.rng.standard_normal(2)
        return {"measurement": {"y": self._y}}

    def state(self) -> np.ndarray:
        """The true state [x, theta, xdot, thetadot]."""
        return np.concatenate([self.data.qpos, self.data.qvel])

    def scalars(self) -> dict[str, float]:
        q, v = self.data.qpos, self.data.qvel
        return {"x": float(q[0]), "theta": float(q[1]), "xdot": float(v[0]), "thetadot": float(v[1]),
                "force": self.force}
