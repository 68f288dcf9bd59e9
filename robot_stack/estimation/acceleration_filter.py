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
than the arithmetic it does. Each channel's predict and correct are written out on scalars
(`acceleration_update`: the covariance as its upper triangle, so it stays exactly symmetric);
`update` evaluates them for all channels as one generated, compiled CasADi function on
persistent buffers (`state` and `covariance` are updated in place, a few microseconds a call),
`predict` on Python floats; both are the same operations in the same order, bit for bit. The
results equal the per-channel matrix form to rounding (tests/estimation: a per-channel
reference to 1e-12; BLAS's fused multiply-adds make the matrix form itself differ in the last bits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from robot_stack import codegen
from robot_stack.config import Config
from robot_stack.estimation.acceleration_update import BatchedUpdate, channel_predict, full, upper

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


class _Discretisation(NamedTuple):
    """F(dt) (3, 3), the per-channel Q(dt) (n, 3, 3), and the same as the floats the channel
    functions take: F's f01 = dt, f02 = dt^2 / 2 and each channel's Q upper triangle (6,);
    `params` (2 + 6n,) the same numbers as the generated update's `step` input."""

    dt: float
    F: np.ndarray
    Q: np.ndarray
    f01: float
    f02: float
    noise: list[tuple[float, ...]]
    params: np.ndarray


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
                 initial_acceleration_var: float | Sequence[float], on_invalid: str = "raise",
                 codegen_options: codegen.CodegenOptions | None = None) -> None:
        """n_channels >= 1; q_jerk [unit^2/s^5] > 0; r_position [unit^2] > 0; r_velocity [unit^2/s^2] > 0
        or None (position only); the initial variances of velocity and acceleration (the first
        measurement sets position, and velocity if measured, the rest starts at 0);
        codegen_options: how the update function runs (default: compiled, cached;
        `acceleration_update.CODEGEN_OPTIONS`)."""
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
        self._batch = BatchedUpdate(n, self.r_position, self.r_velocity, codegen_options)
        self._shape = (n,)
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
        self.state[:] = 0.0
        self.covariance[:] = 0.0

    @property
    def state(self) -> np.ndarray:
        """(n, 3): rows the channels, columns p, v, a; the filter's own array, updated in place."""
        return self._batch.state

    @property
    def covariance(self) -> np.ndarray:
        """(n, 3, 3): one symmetric 3x3 per channel; the filter's own array, updated in place."""
        return self._batch.covariance

    @property
    def initialised(self) -> bool:
        return self.stamp is not None

    # -- validation -------------------------------------------------------------------
    def _vector(self, x, name: str) -> np.ndarray | None:
        """x as an (n,) float array (ValueError naming it unless it is (n,) and finite)."""
        if x is None:
            return None
        a = np.asarray(x, dtype=float)
        if a.ndim <= 1:
            a = a.reshape(-1)
        if a.shape != self._shape:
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
        f01, f02 = float(F[0, 1]), float(F[0, 2])
        noise = [upper(Qi) for Qi in Q.reshape(self.n, 9).tolist()]
        step = _Discretisation(dt, F, Q, f01, f02, noise, np.array([f01, f02, *sum(noise, ())]))
        self._cached = [step] + self._cached[:CACHED_STEPS - 1]
        return step

    def _channels(self) -> list[tuple[list[float], tuple[float, ...]]]:
        """(x (3,), P upper triangle (6,)) of each channel, as floats, from state and covariance
        (symmetric: its lower triangle is not read)."""
        cov = self.covariance.reshape(-1).tolist()
        return [(x, upper(cov[9 * i:9 * i + 9])) for i, x in enumerate(self.state.tolist())]

    def _store(self, channels: list[tuple[Sequence[float], Sequence[float]]]) -> None:
        """state (n, 3) and covariance (n, 3, 3) (in place) from the channels' floats."""
        self.state[:] = [x for x, _ in channels]
        self.covariance.reshape(self.n, 9)[:] = [full(P) for _, P in channels]

    def _predicted(self, channels, dt: float):
        """The channels propagated by dt > 0 [s]."""
        step = self._transition_and_noise(dt)
        return [channel_predict(x, P, step.f01, step.f02, Q) for (x, P), Q in zip(channels, step.noise)]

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
        # predict (if time went on) and correct all channels in one call of the generated function
        batch = self._batch
        batch.update(self._transition_and_noise(t - self.stamp).params if t > self.stamp else None, p, v)
        self.stamp = t
        e = batch.estimate.copy()
        n = self.n
        return AccelerationEstimate(t, e[0:n], e[n:2 * n], e[2 * n:3 * n], e[3 * n:])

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
        position, velocity, acceleration = self.state.T.copy()   # one copy: its rows
        return AccelerationEstimate(self.stamp, position, velocity, acceleration, self.covariance[:, 2, 2].copy())

    # -- the node ---------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Node form: inputs {"position": (n,), optional "velocity": (n,)} -> estimate dict
        (stamp, position, velocity, acceleration, acceleration_var)."""
        if "position" not in inputs:
            raise ValueError("inputs must hold 'position'")
        return self.update(t, inputs["position"], inputs.get("velocity")).as_dict()

