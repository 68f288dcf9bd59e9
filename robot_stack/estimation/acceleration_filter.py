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

Implementation: the filter runs at 400 Hz on a few channels, where a numpy call costs more
than the arithmetic it does; each channel's predict and correct are therefore written out on
Python floats (the covariance as its upper triangle, so it stays exactly symmetric), and
`state` / `covariance` are converted from and back to numpy arrays once per update. The
results equal the batched matrix form to rounding (tests/estimation: a per-channel reference
to 1e-12; BLAS's fused multiply-adds make the matrix form itself differ in the last bits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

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


# -- one channel on Python floats ----------------------------------------------------------
# A channel's state is x = (p, v, a) and its covariance the upper triangle
# P = (p00, p01, p02, p11, p12, p22) of the symmetric 3x3. The products below are the matrix
# products of the module docstring written out (for 3x3 matrices a numpy call costs ~1 us, the
# arithmetic ~20 ns): dropping the terms with F's, H's zeros, and computing only the upper
# triangle of each symmetric result.

def _upper(P: Sequence[float]) -> tuple[float, ...]:
    """The upper triangle (6,) of a row-major 3x3 (9,)."""
    return P[0], P[1], P[2], P[4], P[5], P[8]


def _full(P: Sequence[float]) -> tuple[float, ...]:
    """The row-major symmetric 3x3 (9,) of an upper triangle (6,)."""
    p00, p01, p02, p11, p12, p22 = P
    return p00, p01, p02, p01, p11, p12, p02, p12, p22


def _predict_channel(x: Sequence[float], P: Sequence[float], f01: float, f02: float,
                     Q: Sequence[float]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """x <- F x, P <- F P F' + Q with F = [[1, f01, f02], [0, 1, f01], [0, 0, 1]] (transition(dt))."""
    x0, x1, x2 = x
    p00, p01, p02, p11, p12, p22 = P
    # M = F P (the rows needed for the upper triangle of M F')
    m00 = p00 + f01 * p01 + f02 * p02
    m01 = p01 + f01 * p11 + f02 * p12
    m02 = p02 + f01 * p12 + f02 * p22
    m11 = p11 + f01 * p12
    m12 = p12 + f01 * p22
    q00, q01, q02, q11, q12, q22 = Q
    x_new = (x0 + f01 * x1 + f02 * x2, x1 + f01 * x2, x2)
    P_new = (m00 + f01 * m01 + f02 * m02 + q00, m01 + f01 * m02 + q01, m02 + q02,
             m11 + f01 * m12 + q11, m12 + q12, p22 + q22)
    return x_new, P_new


def _correct_channel_position(x: Sequence[float], P: Sequence[float], p: float,
                              r_p: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The update with a measured position (H = [1, 0, 0], variance r_p), Joseph form."""
    x0, x1, x2 = x
    p00, p01, p02, p11, p12, p22 = P
    s = p00 + r_p                                   # innovation variance
    k0, k1, k2 = p00 / s, p01 / s, p02 / s          # gain K = P H' / s
    e = p - x0
    x_new = (x0 + k0 * e, x1 + k1 * e, x2 + k2 * e)
    # Joseph form (I - K H) P (I - K H)' + K r_p K' with I - K H = [[1 - k0, 0, 0], [-k1, 1, 0], [-k2, 0, 1]]:
    # B = (I - K H) P, rows b0, b1, b2
    a00 = 1.0 - k0
    b00, b01, b02 = a00 * p00, a00 * p01, a00 * p02
    b10, b11, b12 = p01 - k1 * p00, p11 - k1 * p01, p12 - k1 * p02
    b20, b22 = p02 - k2 * p00, p22 - k2 * p02
    P_new = (b00 * a00 + r_p * (k0 * k0), b01 - b00 * k1 + r_p * (k0 * k1), b02 - b00 * k2 + r_p * (k0 * k2),
             b11 - b10 * k1 + r_p * (k1 * k1), b12 - b10 * k2 + r_p * (k1 * k2), b22 - b20 * k2 + r_p * (k2 * k2))
    return x_new, P_new


def _correct_channel_position_velocity(x: Sequence[float], P: Sequence[float], p: float, v: float, r_p: float,
                                       r_v: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The update with a measured position and velocity (H = [[1, 0, 0], [0, 1, 0]], R =
    diag(r_p, r_v)), S (2x2) inverted in closed form, Joseph form."""
    x0, x1, x2 = x
    p00, p01, p02, p11, p12, p22 = P
    s00, s01, s11 = p00 + r_p, p01, p11 + r_v        # S = H P H' + R
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det  # S^-1
    # K = P H' S^-1 (3x2): row i from (P[i, 0], P[i, 1])
    k00, k01 = p00 * i00 + p01 * i01, p00 * i01 + p01 * i11
    k10, k11 = p01 * i00 + p11 * i01, p01 * i01 + p11 * i11
    k20, k21 = p02 * i00 + p12 * i01, p02 * i01 + p12 * i11
    e0, e1 = p - x0, v - x1
    x_new = (x0 + (k00 * e0 + k01 * e1), x1 + (k10 * e0 + k11 * e1), x2 + (k20 * e0 + k21 * e1))
    # Joseph form A P A' + K R K' with A = I - K H = [[a00, a01, 0], [a10, a11, 0], [a20, a21, 1]]
    a00, a01 = 1.0 - k00, -k01
    a10, a11 = -k10, 1.0 - k11
    a20, a21 = -k20, -k21
    # B = A P, rows b0, b1, b2
    b00, b01, b02 = a00 * p00 + a01 * p01, a00 * p01 + a01 * p11, a00 * p02 + a01 * p12
    b10, b11, b12 = a10 * p00 + a11 * p01, a10 * p01 + a11 * p11, a10 * p02 + a11 * p12
    b20, b21, b22 = a20 * p00 + a21 * p01 + p02, a20 * p01 + a21 * p11 + p12, a20 * p02 + a21 * p12 + p22
    P_new = (b00 * a00 + b01 * a01 + (r_p * k00 * k00 + r_v * k01 * k01),
             b00 * a10 + b01 * a11 + (r_p * k00 * k10 + r_v * k01 * k11),
             b00 * a20 + b01 * a21 + b02 + (r_p * k00 * k20 + r_v * k01 * k21),
             b10 * a10 + b11 * a11 + (r_p * k10 * k10 + r_v * k11 * k11),
             b10 * a20 + b11 * a21 + b12 + (r_p * k10 * k20 + r_v * k11 * k21),
             b20 * a20 + b21 * a21 + b22 + (r_p * k20 * k20 + r_v * k21 * k21))
    return x_new, P_new


class _Discretisation(NamedTuple):
    """F(dt) (3, 3), the per-channel Q(dt) (n, 3, 3), and the same as the floats the channel
    functions take: F's f01 = dt, f02 = dt^2 / 2 and each channel's Q upper triangle (6,)."""

    dt: float
    F: np.ndarray
    Q: np.ndarray
    f01: float
    f02: float
    noise: list[tuple[float, ...]]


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
        self._cached: list[_Discretisation] = []   # newest first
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
    def _vector(self, x, name: str) -> list[float] | None:
        """x as n floats (ValueError naming it unless it is (n,) and finite)."""
        if x is None:
            return None
        a = np.asarray(x, dtype=float)
        if a.ndim <= 1:
            a = a.reshape(-1)
        if a.shape != (self.n,):
            raise ValueError(f"{name} must have shape ({self.n},), got {np.shape(x)}")
        values = a.tolist()
        if not all(map(math.isfinite, values)):  # (for a few channels ~5x faster than np.isfinite)
            raise ValueError(f"{name} must be finite, got {a}")
        return values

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
        if t > self.stamp:
            self._store(self._predicted(self._channels(), t - self.stamp))
            self.stamp = t
        return self.estimate()

    def _transition_and_noise(self, dt: float) -> _Discretisation:
        """F(dt) and the per-channel Q(dt) (as arrays and as the channel functions' floats),
        cached: fixed-rate loops reuse them (steps within DT_REUSE_TOLERANCE relative: float
        rounding of t makes them differ in the last bits), and a loop on a coarser tick grid
        alternates a few step lengths (400 Hz on a 1 ms grid: 2 and 3 ms), each kept (the
        CACHED_STEPS most recent)."""
        for step in self._cached:
            if abs(dt - step.dt) <= DT_REUSE_TOLERANCE * dt:
                return step
        F, Q = transition(dt), np.stack([process_noise(dt, q) for q in self.q_jerk])
        step = _Discretisation(dt, F, Q, float(F[0, 1]), float(F[0, 2]),
                               [_upper(Qi) for Qi in Q.reshape(self.n, 9).tolist()])
        self._cached = [step] + self._cached[:CACHED_STEPS - 1]
        return step

    def _channels(self) -> list[tuple[list[float], tuple[float, ...]]]:
        """(x (3,), P upper triangle (6,)) of each channel, as floats, from state and covariance
        (symmetric: its lower triangle is not read)."""
        cov = self.covariance.reshape(-1).tolist()
        return [(x, _upper(cov[9 * i:9 * i + 9])) for i, x in enumerate(self.state.tolist())]

    def _store(self, channels: list[tuple[Sequence[float], Sequence[float]]]) -> None:
        """state (n, 3) and covariance (n, 3, 3) (new arrays) from the channels' floats."""
        self.state = np.array([x for x, _ in channels])
        self.covariance = np.array([c for _, P in channels for c in _full(P)]).reshape(self.n, 3, 3)

    def _predicted(self, channels, dt: float):
        """The channels propagated by dt > 0 [s]."""
        step = self._transition_and_noise(dt)
        return [_predict_channel(x, P, step.f01, step.f02, Q) for (x, P), Q in zip(channels, step.noise)]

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
        channels = self._channels()   # one conversion from and to numpy for predict + correct
        if t > self.stamp:
            channels = self._predicted(channels, t - self.stamp)
        self._store(self._corrected(channels, p) if v is None else self._corrected_with_velocity(channels, p, v))
        self.stamp = t
        return self.estimate()

    def _corrected(self, channels, p: list[float]):
        """The channels corrected with the measured positions p (n,)."""
        return [_correct_channel_position(x, P, p_i, r_p) for (x, P), p_i, r_p
                in zip(channels, p, self.r_position.tolist())]

    def _corrected_with_velocity(self, channels, p: list[float], v: list[float]):
        """The channels corrected with the measured positions p (n,) and velocities v (n,)."""
        return [_correct_channel_position_velocity(x, P, p_i, v_i, r_p, r_v) for (x, P), p_i, v_i, r_p, r_v
                in zip(channels, p, v, self.r_position.tolist(), self.r_velocity.tolist())]

    def _initialise(self, t: float, p: list[float], v: list[float] | None) -> None:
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
        position, velocity, acceleration = self.state.T.copy()   # one copy: its rows
        return AccelerationEstimate(self.stamp, position, velocity, acceleration, self.covariance[:, 2, 2].copy())

    # -- the node ---------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Node form: inputs {"position": (n,), optional "velocity": (n,)} -> estimate dict
        (stamp, position, velocity, acceleration, acceleration_var)."""
        if "position" not in inputs:
            raise ValueError("inputs must hold 'position'")
        return self.update(t, inputs["position"], inputs.get("velocity")).as_dict()

