"""Task disturbances applied by the plant: forces on the load, pulses on the door.

Each disturbance is built from one `[[disturbances]]` table of a task config and, at
every physics substep, `apply(t, model, data)` computes its value from the current state
(kinematics up to date), adds it to MuJoCo's applied forces and returns it. The plant
clears `xfrc_applied` / `qfrc_applied` before the disturbances of a substep run.

Types (`type = ...`):

- `load_force_constant`: f = `value` [N] along world z on the load's CoM.
- `load_force_sine`: f = a sin(2 pi w z0) [N], z0 = load height [m] (world z of the load's
  CoM minus `height_offset`); a = `amplitude` [N], w = `frequency` [1/m] (paper Sec. IV-A).
- `load_force_sine_exp`: f = a sin(-2 pi wbar z0) + b exp(k . [z0, z0dot]) [N]
  (`amplitude` a, `exp_gain` b, `frequency` wbar, `exponent` k (2,)).
- `door_human_pulses`: a seeded train of force pulses pushing the door at `lever` [m] from
  the hinge, normal to the panel: pulse starts form a Poisson process of `rate` [1/s]
  after `start_time` [s], durations uniform in `duration` [s], magnitudes uniform in
  `force` [N] with a random sign (`direction` "both"), or only opening/closing;
  `shape` "rectangular" or "half_sine". Applied as the hinge torque f * lever [N m].
- `door_box_switch`: the box behind the door is replaced at `time` [s] by one of `box_mass`
  [kg] (a task that switches mid-run): the box body's mass (its inertia about the hinge) and
  the hinge's Coulomb friction change by box_friction_coefficient g box_lever (m_new - m_old)
  [N m] (`box_friction_coefficient` the scene's, 0.4 by default; the lever is the box body's
  offset along the panel, the scene's box_lever). Its value: that friction change [N m] (0 before `time`).
  MuJoCo's constants computed at compile time from the masses (dof_invweight0, which scales
  constraint softness, and body_subtreemass) stay those of the first box.
- `base_push`: a constant force `force` (3,) [N, world] on the robot's trunk at its CoM for
  `duration` [s] from `start_time` [s] (a push test); its value: the force's norm [N] while
  it acts, else 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from robot_stack.config import Config, ConfigError, check_keys

_BODY = mujoco.mjtObj.mjOBJ_BODY
MAX_EXPONENT = 30.0   # load_force_sine_exp: exp(30) b ~ 1e13 b N, a load long run away
DISTURBANCE_TYPES = ("load_force_constant", "load_force_sine", "load_force_sine_exp", "door_human_pulses",
                     "door_box_switch", "base_push")
# The keys of each type's table (besides `type`); any other is a ConfigError naming it.
DISTURBANCE_KEYS = {
    "load_force_constant": ("value", "height_offset"),
    "load_force_sine": ("amplitude", "frequency", "height_offset"),
    "load_force_sine_exp": ("amplitude", "exp_gain", "frequency", "exponent", "height_offset"),
    "door_human_pulses": ("rate", "duration", "force", "lever", "direction", "shape", "start_time"),
    "door_box_switch": ("time", "box_mass", "box_friction_coefficient"),
    "base_push": ("force", "start_time", "duration"),
}


class LoadForce:
    """Base of the z-force disturbances on the `load` body."""

    kind = "load_force"
    uses_rate = True   # whether `force` reads z0dot (else the load's velocity is not computed)

    def __init__(self, cfg: Config, model: mujoco.MjModel) -> None:
        self.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "load")
        if self.body_id < 0:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}' ({cfg.string('type')}) needs a scene with a load")
        self.height_offset = cfg.number("height_offset", 0.0)
        self._vel = np.zeros(6)
        self._data: mujoco.MjData | None = None

    def _bind(self, data: mujoco.MjData) -> None:
        """Views of the load's rows of `data`'s buffers (an attribute of MjData builds a new array
        each time; its buffers live as long as the data)."""
        self._data = data
        self._xipos = data.xipos[self.body_id]
        self._xfrc = data.xfrc_applied[self.body_id]

    def load_height(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float]:
        """(z0, z0dot): load CoM height above `height_offset` [m] and its rate [m/s] (0 if the
        force does not use it)."""
        if data is not self._data:
            self._bind(data)
        z0 = float(self._xipos[2]) - self.height_offset
        if not self.uses_rate:
            return z0, 0.0
        mujoco.mj_objectVelocity(model, data, _BODY, self.body_id, self._vel, 0)
        return z0, float(self._vel[5])

    def force(self, z0: float, z0dot: float) -> float:
        raise NotImplementedError

    def apply(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        z0, z0dot = self.load_height(model, data)
        f = self.force(z0, z0dot)
        if not math.isfinite(f):
            raise FloatingPointError(f"{type(self).__name__}: non-finite force at z0={z0}, z0dot={z0dot}")
        self._xfrc[2] += f
        return f


class LoadForceConstant(LoadForce):
    uses_rate = False

    def __init__(self, cfg: Config, model: mujoco.MjModel) -> None:
        super().__init__(cfg, model)
        self.value = cfg.number("value")

    def force(self, z0: float, z0dot: float) -> float:
        return self.value


class LoadForceSine(LoadForce):
    uses_rate = False

    def __init__(self, cfg: Config, model: mujoco.MjModel) -> None:
        super().__init__(cfg, model)
        self.amplitude = cfg.number("amplitude")
        self.frequency = cfg.number("frequency")

    def force(self, z0: float, z0dot: float) -> float:
        return self.amplitude * math.sin(2.0 * math.pi * self.frequency * z0)


class LoadForceSineExp(LoadForce):
    def __init__(self, cfg: Config, model: mujoco.MjModel) -> None:
        super().__init__(cfg, model)
        self.amplitude = cfg.number("amplitude")
        self.exp_gain = cfg.number("exp_gain")
        self.frequency = cfg.number("frequency")
        self.exponent = cfg.vector("exponent", length=2)

    def force(self, z0: float, z0dot: float) -> float:
        k0, k1 = self.exponent
        # the exponent capped at MAX_EXPONENT: beyond it the load has run away (a collection run
        # stops there), and exp would overflow before the run could stop
        return (self.amplitude * math.sin(-2.0 * math.pi * self.frequency * z0)
                + self.exp_gain * math.exp(min(k0 * z0 + k1 * z0dot, MAX_EXPONENT)))


@dataclass
class Pulse:
    start: float     # s
    duration: float  # s
    force: float     # N (signed: + opens the door)


@dataclass
class DoorHumanPulses:
    """Random force pulses on the door (see module docstring); deterministic given the rng."""

    rate: float
    duration: tuple[float, float]
    force_range: tuple[float, float]
    lever: float
    direction: str
    shape: str
    start_time: float
    rng: np.random.Generator
    dof_adr: int
    pulses: list[Pulse] = field(default_factory=list)
    kind = "door_torque"

    @classmethod
    def from_config(cls, cfg: Config, model: mujoco.MjModel, rng: np.random.Generator) -> "DoorHumanPulses":
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "door_hinge")
        if j < 0:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}' (door_human_pulses) needs a scene with a door")
        dur = cfg.vector("duration", length=2)
        frc = cfg.vector("force", length=2)
        for key, (lo, hi) in (("duration", dur), ("force", frc)):
            if not 0.0 <= lo <= hi:
                raise ConfigError(f"{cfg.source}: key '{cfg.path}.{key}' must be 0 <= min <= max, got {[lo, hi]}")
        if dur[1] <= 0.0:
            raise ConfigError(f"{cfg.source}: key '{cfg.path}.duration' must have a positive maximum")
        out = cls(rate=cfg.positive("rate"), duration=tuple(dur), force_range=tuple(frc),
                  lever=cfg.positive("lever"),
                  direction=cfg.string("direction", choices=["both", "open", "close"]),
                  shape=cfg.string("shape", choices=["rectangular", "half_sine"]),
                  start_time=cfg.number("start_time", min=0.0), rng=rng, dof_adr=int(model.jnt_dofadr[j]))
        out._next_start = out.start_time + out.rng.exponential(1.0 / out.rate)
        return out

    def _extend(self, t: float) -> None:
        """Draw pulses until the next one starts after t (draw order fixed: rate-independent)."""
        while self._next_start <= t:
            d = self.rng.uniform(*self.duration)
            f = self.rng.uniform(*self.force_range)
            if self.direction == "close" or (self.direction == "both" and self.rng.random() < 0.5):
                f = -f
            self.pulses.append(Pulse(self._next_start, d, f))
            self._next_start = self._next_start + d + self.rng.exponential(1.0 / self.rate)

    def force(self, t: float) -> float:
        """The pushing force [N] at time t (+: opening)."""
        self._extend(t)
        for p in reversed(self.pulses):
            if p.start <= t < p.start + p.duration:
                if self.shape == "rectangular":
                    return p.force
                return p.force * math.sin(math.pi * (t - p.start) / p.duration)
            if p.start + p.duration <= t:
                break
        return 0.0

    def apply(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        tau = self.force(t) * self.lever
        data.qfrc_applied[self.dof_adr] += tau
        return tau


class DoorBoxSwitch:
    """The door's box replaced at a time (see module docstring)."""

    kind = "door_torque"

    def __init__(self, cfg: Config, model: mujoco.MjModel) -> None:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "door_hinge")
        box = mujoco.mj_name2id(model, _BODY, "door_box")
        if j < 0 or box < 0:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}' (door_box_switch) needs a scene with a door and its box")
        self.time = cfg.number("time", min=0.0)
        self.box_mass = cfg.number("box_mass", min=0.0)
        mu = cfg.number("box_friction_coefficient", 0.4, min=0.0)
        self.dof_adr, self.body_id = int(model.jnt_dofadr[j]), box
        lever = abs(float(model.body_pos[box][1]))   # the box body: box_lever along the panel (door frame y)
        g = -float(model.opt.gravity[2])
        self.old_mass = float(model.body_mass[box])
        self.old_friction = float(model.dof_frictionloss[self.dof_adr])
        self.friction_change = mu * g * lever * (self.box_mass - self.old_mass)   # N m
        if self.old_friction + self.friction_change < 0.0:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}': box_mass {self.box_mass} leaves a negative friction")
        self.switched = False

    def apply(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        if t + 1e-12 < self.time:
            return 0.0
        if not self.switched:
            model.body_mass[self.body_id] = self.box_mass
            model.dof_frictionloss[self.dof_adr] = self.old_friction + self.friction_change
            self.switched = True
        return self.friction_change


class BasePush:
    """A constant force on the trunk over a time window (see the module docstring)."""

    kind = "base_force"

    def __init__(self, cfg: Config, model: mujoco.MjModel) -> None:
        self.body = mujoco.mj_name2id(model, _BODY, "trunk")
        if self.body < 0:
            raise ConfigError(f"{cfg.source}: table '{cfg.path}' (base_push) needs a robot with a 'trunk' body")
        self.force = np.asarray(cfg.vector("force", length=3), float)
        self.start_time = cfg.number("start_time", min=0.0)
        self.duration = cfg.positive("duration")

    def apply(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        if not self.start_time <= t < self.start_time + self.duration:
            return 0.0
        data.xfrc_applied[self.body, 0:3] += self.force
        return float(np.linalg.norm(self.force))


def make_disturbance(cfg: Config, model: mujoco.MjModel, rng: np.random.Generator):
    """The disturbance object of one `[[disturbances]]` table."""
    kind = cfg.string("type", choices=DISTURBANCE_TYPES)
    check_keys(cfg, ("type",) + DISTURBANCE_KEYS[kind])
    if kind == "load_force_constant":
        return LoadForceConstant(cfg, model)
    if kind == "load_force_sine":
        return LoadForceSine(cfg, model)
    if kind == "load_force_sine_exp":
        return LoadForceSineExp(cfg, model)
    if kind == "door_box_switch":
        return DoorBoxSwitch(cfg, model)
    if kind == "base_push":
        return BasePush(cfg, model)
    return DoorHumanPulses.from_config(cfg, model, rng)
