"""Constant-acceleration Kalman filter: estimates an object's acceleration from its position.

Each of the `n` channels (e.g. the load's x, y, z, or the door angle) has the state
s = (p, v, a) [unit, unit/s, unit/s^2] driven by white jerk j(t) of power spectral density
`q` [unit^2 / s^5]:

    ds/dt = A s + [0, 0, 1]^T j,     A = [[0, 1, 0], [0, 0, 1], [0, 0, 0]].

Exact discretisation over a step dt (any dt >= 0; steps may vary):

    F(dt) = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],
    Q(dt) = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]].

Measurements: the position (variance `r_position` [unit^2]) and optionally the velocity
(variance `r_velocity` [unit^2/s^2]). Channels are independent; q and the variances may
be one number for all channels or one per channel.

Invalid measurements (NaN/inf, wrong shape): `on_invalid = "raise"` (default) raises a
ValueError and leaves the filter unchanged; `"skip"` predicts to t without a measurement
update and counts the sample in `rejected`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from robot_stack.config import Config

DT_REUSE_TOLERANCE = 1e-9  # relative difference of two steps below which F(dt), Q(dt) are reused
CACHED_STEPS = 4           # step lengths whose F, Q are kept


def transition(dt: float) -> np.ndarray:
    """F(dt) (3, 3) of the constant-acceleration model."""
    return np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


def process_noise(dt: float, q: float) -> np.ndarray:
    """Q(dt) (3, 3): covariance of the state increment under white jerk of PSD q over dt."""
    d2 = dt * dt
    d3 = d2 * dt
    return q * np.array([[d3 * d2 / 20.0, d2 * d2 / 8.0, d3 / 6.0],
                         [d2 * d2 / 8.0, d3 / 3.0, d2 / 2.0],
                         [d3 / 6.0, d2 / 2.0, dt]])


def _per_channel(value: float | Sequence[float], n: int, name: str, allow_zero: bool = False) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,):
        raise ValueError(f"{name} must be one number or {n} numbers (one per channel), got {a.size}")
    if not np.all(np.isfinite(a)) or np.any(a < 0) or (not allow_zero and np.any(a == 0)):
        raise ValueError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {a}")
    return a


@dataclass(frozen=True)
class AccelerationEstimate:
    """The filter's estimate at `stamp` [s]: each (n,) in the channel's units (unit, unit/s, unit/s^2),
    and the (n,) variances of the acceleration estimate."""

    stamp: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    acceleration_var: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"stamp": np.array(self.stamp), "position": self.position, "velocity": self.velocity,
                "acceleration": self.acceleration, "acceleration_var": self.acceleration_var}


class ConstantAccelerationFilter:
    """Kalman filter on (position, velocity, acceleration) per channel (see the module docstring)."""

    def __init__(self, n_channels: int, q_jerk: float | Sequence[float], r_position: float | Sequence[float],
                 r_velocity: float | Sequence[float] | None, initial_velocity_var: float | Sequence[float],
                 initial_acceleration_var: float | Sequence[float], on_invalid: str = "raise") -> None:
        """n_channels >= 1; q_jerk [unit^2/s^5] > 0; r_position [unit^2] > 0; r_velocity [unit^2/s^2] > 0
        or None (position only); the initial variances of velocity and acceleration (the first
        measurement sets position, and velocity if measured, the rest starts at 0)."""
        if int(n_channels) != n_channels or n_channels < 1:
            raise ValueError(f"n_channels must be a positive integer, got {n_channels}")
        if on_invalid not in ("raise", "skip"):
            raise ValueError(f"on_invalid must be 'raise' or 'skip', got {on_invalid!r}")
        n = int(n_channels)
        self.n = n
        self.q_jerk = _per_channel(q_jerk, n, "q_jerk")
        self.r_position = _per_channel(r_position, n, "r_position")
        self.r_velocity = None if r_velocity is None else _per_channel(r_velocity, n, "r_velocity")
        self.initial_velocity_var = _per_channel(initial_velocity_var, n, "initial_velocity_var")
        self.initial_acceleration_var = _per_channel(initial_acceleration_var, n, "initial_acceleration_var")
        self.on_invalid = on_invalid
        self.rejected = 0
        self._cached: list[tuple[float, np.ndarray, np.ndarray]] = []   # (dt, F, Q), newest first
        self.reset()

    @classmethod
    def from_config(cls, cfg: Config, n_channels: int | None = None) -> "ConstantAccelerationFilter":
        """From a table with n_channels (or the argument), q_jerk, r_position, optional r_velocity,
        measure_velocity (bool), r_velocity (if measured), initial_velocity_var,
        initial_acceleration_var, on_invalid (configs/estimation/*.toml); each number may be a
        list of one per channel."""
        n = cfg.integer("n_channels", min=1) if n_channels is None else n_channels

        def numbers(key: str):
            value = cfg.get(key)  # ConfigError naming the key if absent
            return cfg.vector(key, length=n) if isinstance(value, list) else cfg.positive(key)

        measure_velocity = cfg.get("measure_velocity", type=bool)
        return cls(n, numbers("q_jerk"), numbers("r_position"),
                   numbers("r_velocity") if measure_velocity else None,
                   numbers("initial_velocity_var"), numbers("initial_acceleration_var"),
                   cfg.string("on_invalid", choices=("raise", "skip")))

    def reset(self) -> None:
        """Forget everything: the next update initialises the state from its measurement."""
        self.stamp: float | None = None
        self.state = np.zeros((self.n, 3))          # rows: channels; columns: p, v, a
        self.covariance = np.zeros((self.n, 3, 3))  # one 3x3 per channel

    @property
    def initialised(self) -> bool:
        return self.stamp is not None

    # -- validation -------------------------------------------------------------------
    def _vector(self, x, name: str) -> np.ndarray | None:
        if x is None:
            return None
        a = np.asarray(x, dtype=float)
        if a.ndim <= 1:
            a = a.reshape(-1)
        if a.shape != (self.n,):
            raise ValueError(f"{name} must have shape ({self.n},), got {np.shape(x)}")
        if not all(map(math.isfinite, a.tolist())):  # (for a few channels ~5x faster than np.isfinite)
            raise ValueError(f"{name} must be finite, got {a}")
        return a

    def _check_time(self, t: float) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        if self.stamp is not None and t < self.stamp:
            raise ValueError(f"t = {t} s is before the filter's time {self.stamp} s (time must not go back)")
        return t

    # -- the filter -------------------------------------------------------------------
    def predict(self, t: float) -> AccelerationEstimate:
        """Propagate the estimate to time t [s] (>= the last stamp) without a measurement."""
        t = self._check_time(t)
        if self.stamp is None:
            raise ValueError("predict() before the first update(): the filter has no state yet")
        dt = t - self.stamp
        if dt > 0.0:
            F, Q = self._transition_and_noise(dt)
            self.state = self.state @ F.T
            self.covariance = F @ self.covariance @ F.T + Q
            self.stamp = t
        return self.estimate()

    def _transition_and_noise(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """F(dt) and the per-channel Q(dt), cached: fixed-rate loops reuse them (steps within
        DT_REUSE_TOLERANCE relative: float rounding of t makes them differ in the last bits),
        and a loop on a coarser tick grid alternates a few step lengths (400 Hz on a 1 ms grid:
        2 and 3 ms), each kept (the CACHED_STEPS most recent)."""
        for cached_dt, F, Q in self._cached:
            if abs(dt - cached_dt) <= DT_REUSE_TOLERANCE * dt:
                return F, Q
        F, Q = transition(dt), np.stack([process_noise(dt, q) for q in self.q_jerk])
        self._cached = [(dt, F, Q)] + self._cached[:CACHED_STEPS - 1]
        return F, Q

    def update(self, t: float, position, velocity=None) -> AccelerationEstimate:
        """Predict to t [s], then correct with the measured position (n,) and, if the filter was
        built with r_velocity, the velocity (n,); returns the estimate at t."""
        t = self._check_time(t)
        try:
            p = self._vector(position, "position")
            v = self._vector(velocity, "velocity")
            if v is not None and self.r_velocity is None:
                raise ValueError("velocity given but the filter has no r_velocity (built for position only)")
        except ValueError:
            if self.on_invalid == "raise" or self.stamp is None:
                raise
            self.rejected += 1
            return self.predict(t)
        if self.stamp is None:
            self._initialise(t, p, v)
            return self.estimate()
        self.predict(t)
        if v is None:
            self._correct_position(p)
        else:
            self._correct_position_velocity(p, v)
        return self.estimate()

    def _initialise(self, t: float, p: np.ndarray, v: np.ndarray | None) -> None:
        self.stamp = t
        self.state[:] = 0.0
        self.state[:, 0] = p
        self.covariance[:] = 0.0
        self.covariance[:, 0, 0] = self.r_position
        if v is not None:
            self.state[:, 1] = v
            self.covariance[:, 1, 1] = self.r_velocity
        else:
            self.covariance[:, 1, 1] = self.initial_velocity_var
        self.covariance[:, 2, 2] = self.initial_acceleration_var

    def _correct_position(self, p: np.ndarray) -> None:
        P = self.covariance
        s = P[:, 0, 0] + self.r_position                  # (n,) innovation variance
        K = P[:, :, 0] / s[:, None]                       # (n, 3) gain
        innovation = p - self.state[:, 0]
        self.state += K * innovation[:, None]
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T, H = [1, 0, 0]
        I_KH = np.eye(3)[None] - K[:, :, None] * np.array([1.0, 0.0, 0.0])[None, None, :]
        self.covariance = I_KH @ P @ I_KH.transpose(0, 2, 1) + self.r_position[:, None, None] * (
            K[:, :, None] * K[:, None, :])

    def _correct_position_velocity(self, p: np.ndarray, v: np.ndarray) -> None:
        # all channels at once: H = [[1, 0, 0], [0, 1, 0]], S (n, 2, 2) inverted in closed form
        P = self.covariance
        s00 = P[:, 0, 0] + self.r_position
        s11 = P[:, 1, 1] + self.r_velocity
        s01 = P[:, 0, 1]
        det = s00 * s11 - s01 * s01
        S_inv = np.empty((self.n, 2, 2))
        S_inv[:, 0, 0] = s11 / det
        S_inv[:, 1, 1] = s00 / det
        S_inv[:, 0, 1] = S_inv[:, 1, 0] = -s01 / det
        K = P[:, :, 0:2] @ S_inv                                      # (n, 3, 2)
        innovation = np.stack([p - self.state[:, 0], v - self.state[:, 1]], axis=1)
        self.state += np.einsum("nij,nj->ni", K, innovation)
        I_KH = np.broadcast_to(np.eye(3), (self.n, 3, 3)).copy()
        I_KH[:, :, 0:2] -= K
        R = np.zeros((self.n, 2, 2))
        R[:, 0, 0], R[:, 1, 1] = self.r_position, self.r_velocity
        self.covariance = I_KH @ P @ I_KH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)  # Joseph form

    def estimate(self) -> AccelerationEstimate:
        """The current estimate (copies)."""
        if self.stamp is None:
            raise ValueError("the filter has no estimate before its first update()")
        return AccelerationEstimate(self.stamp, self.state[:, 0].copy(), self.state[:, 1].copy(),
                                    self.state[:, 2].copy(), self.covariance[:, 2, 2].copy())

    # -- the node ---------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Node form: inputs {"position": (n,), optional "velocity": (n,)} -> estimate dict
        (stamp, position, velocity, acceleration, acceleration_var)."""
        if "position" not in inputs:
            raise ValueError("inputs must hold 'position'")
        return self.update(t, inputs["position"], inputs.get("velocity")).as_dict()

