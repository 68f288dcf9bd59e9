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
        self._cached_dt: float | None = None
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
    # The channels are updated one by one on Python floats (state s = [p, v, a], the covariance
    # as nested lists): for 1-3 channels of 3 states this is ~5x faster than batched numpy on
    # (n, 3, 3) arrays, whose per-call overhead dominates at this size (the estimator runs it at
    # 1 kHz). tests/estimation/test_acceleration_filter.py checks it against the matrix form.
    def _noise(self, dt: float) -> list:
        """Q(dt) per channel as nested lists (reused while dt stays the same)."""
        # fixed-rate loops reuse Q (steps equal to DT_REUSE_TOLERANCE relative: float rounding
        # of t makes them differ in the last bits)
        if self._cached_dt is None or abs(dt - self._cached_dt) > DT_REUSE_TOLERANCE * dt:
            self._cached_dt = dt
            self._Q = [process_noise(dt, q).tolist() for q in self.q_jerk]
        return self._Q

    def predict(self, t: float) -> AccelerationEstimate:
        """Propagate the estimate to time t [s] (>= the last stamp) without a measurement."""
        t = self._check_time(t)
        if self.stamp is None:
            raise ValueError("predict() before the first update(): the filter has no state yet")
        dt = t - self.stamp
        if dt > 0.0:
            S, P = self.state.tolist(), self.covariance.tolist()
            for s, Pc, Q in zip(S, P, self._noise(dt)):
                _predict_channel(s, Pc, dt, Q)
            self.state, self.covariance = np.array(S), np.array(P)
            self.stamp = t
        return self.estimate()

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
        dt = t - self.stamp
        S, P = self.state.tolist(), self.covariance.tolist()
        Qs = self._noise(dt) if dt > 0.0 else None
        for i, (s, Pc) in enumerate(zip(S, P)):
            if Qs is not None:
                _predict_channel(s, Pc, dt, Qs[i])
            if v is None:
                _correct_position_channel(s, Pc, float(p[i]), float(self.r_position[i]))
            else:
                _correct_position_velocity_channel(s, Pc, float(p[i]), float(v[i]), float(self.r_position[i]),
                                                   float(self.r_velocity[i]))
        self.state, self.covariance = np.array(S), np.array(P)
        self.stamp = t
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


# -- one channel on floats (s = [p, v, a] and the 3x3 covariance P as lists, updated in place) --
def _predict_channel(s: list, P: list, dt: float, Q: list) -> None:
    """s <- F s, P <- F P F^T + Q with F = F(dt) (P symmetric)."""
    h = 0.5 * dt * dt
    s[0] += dt * s[1] + h * s[2]
    s[1] += dt * s[2]
    (p00, p01, p02), (_, p11, p12), (_, _, p22) = P
    r00, r01, r02 = p00 + dt * p01 + h * p02, p01 + dt * p11 + h * p12, p02 + dt * p12 + h * p22  # row 0 of F P
    r11, r12 = p11 + dt * p12, p12 + dt * p22                                                # row 1
    a00 = r00 + dt * r01 + h * r02 + Q[0][0]
    a01 = r01 + dt * r02 + Q[0][1]
    a02 = r02 + Q[0][2]
    a11 = r11 + dt * r12 + Q[1][1]
    a12 = r12 + Q[1][2]
    a22 = p22 + Q[2][2]
    P[0][:] = (a00, a01, a02)
    P[1][:] = (a01, a11, a12)
    P[2][:] = (a02, a12, a22)


def _joseph(P: list, k0: tuple, k1: tuple | None, r0: float, r1: float) -> None:
    """P <- (I - K H) P (I - K H)^T + K R K^T (Joseph form; P symmetric) for the position
    measured (gain column k0, variance r0) and, if k1 is given, the velocity (k1, r1)."""
    (p00, p01, p02), (_, p11, p12), (_, _, p22) = P
    x0, x1, x2 = k0
    y0, y1, y2 = k1 if k1 is not None else (0.0, 0.0, 0.0)
    # A = I - K H = [[1 - x0, -y0, 0], [-x1, 1 - y1, 0], [-x2, -y2, 1]]
    a00, a01, a10, a11, a20, a21 = 1.0 - x0, -y0, -x1, 1.0 - y1, -x2, -y2
    b00, b01, b02 = a00 * p00 + a01 * p01, a00 * p01 + a01 * p11, a00 * p02 + a01 * p12  # rows of A P
    b10, b11, b12 = a10 * p00 + a11 * p01, a10 * p01 + a11 * p11, a10 * p02 + a11 * p12
    b20, b21, b22 = (a20 * p00 + a21 * p01 + p02, a20 * p01 + a21 * p11 + p12, a20 * p02 + a21 * p12 + p22)
    c00 = b00 * a00 + b01 * a01 + r0 * x0 * x0 + r1 * y0 * y0
    c01 = b00 * a10 + b01 * a11 + r0 * x0 * x1 + r1 * y0 * y1
    c02 = b00 * a20 + b01 * a21 + b02 + r0 * x0 * x2 + r1 * y0 * y2
    c11 = b10 * a10 + b11 * a11 + r0 * x1 * x1 + r1 * y1 * y1
    c12 = b10 * a20 + b11 * a21 + b12 + r0 * x1 * x2 + r1 * y1 * y2
    c22 = b20 * a20 + b21 * a21 + b22 + r0 * x2 * x2 + r1 * y2 * y2
    P[0][:] = (c00, c01, c02)
    P[1][:] = (c01, c11, c12)
    P[2][:] = (c02, c12, c22)


def _correct_position_channel(s: list, P: list, p: float, r_p: float) -> None:
    """Kalman correction with the position measured (variance r_p)."""
    S = P[0][0] + r_p
    k = (P[0][0] / S, P[1][0] / S, P[2][0] / S)
    e = p - s[0]
    s[0] += k[0] * e
    s[1] += k[1] * e
    s[2] += k[2] * e
    _joseph(P, k, None, r_p, 0.0)


def _correct_position_velocity_channel(s: list, P: list, p: float, v: float, r_p: float, r_v: float) -> None:
    """Kalman correction with position and velocity measured (variances r_p, r_v); S (2x2)
    inverted in closed form."""
    s00, s01, s11 = P[0][0] + r_p, P[0][1], P[1][1] + r_v
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    (p00, p01, _), (p10, p11, _), (p20, p21, _) = P
    k0 = (p00 * i00 + p01 * i01, p10 * i00 + p11 * i01, p20 * i00 + p21 * i01)  # gain of the position
    k1 = (p00 * i01 + p01 * i11, p10 * i01 + p11 * i11, p20 * i01 + p21 * i11)  # gain of the velocity
    e0, e1 = p - s[0], v - s[1]
    s[0] += k0[0] * e0 + k1[0] * e1
    s[1] += k0[1] * e0 + k1[1] * e1
    s[2] += k0[2] * e0 + k1[2] * e1
    _joseph(P, k0, k1, r_p, r_v)
