"""Walking under the B1 + Z1 manipulation core: the gait's contact schedule as the MPC's
per-stage parameters and the whole-body QP's swing-foot targets (robot_stack.locomotion
holds the gait itself).

One clock drives both sides: `Walking` holds the gait's `ContactSchedule` (sim time in
lockstep, the nodes' clock in real time), started by [walking] start_s and stopped by
stop_s.

- MPC (`Walking.horizon`): stance flags per stage by the schedule's majority rule (a foot
  is in stance over a stage it stands for at least half of; the stage grid stays uniform
  and starts at the tick, so a contact switch is off by at most half a stage, 33 ms at
  N = 15 over 1 s, and unbiased), each foot's position per stage (where it stands now
  until its next touch-down, then the foothold of that touch-down), the static weight
  shared by the stance feet of each stage as the foot forces' reference, and the base
  reference moving with the commanded velocity.
- Footholds: the Raibert / capture-point rule (locomotion.footholds) at each touch-down's
  time, around the nominal stance footprint (the start posture's feet in the base frame)
  turned by the reference yaw, with the measured base velocity against the command.
- WBC (`Walking.swing_targets`): the stance flags at the tick from the same schedule, and
  for a foot in swing the quintic swing curve from where it lifted off to its foothold
  (position, velocity, acceleration). Touch-down follows the schedule (the plant's contact
  sensing is not used): the curve ends the gait's touchdown_depth_m below the foothold, so
  a foot meets the ground early, still moving down, rather than late; an early contact
  is then held by the curve's end point until the schedule switches it to stance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.locomotion import ContactSchedule, SwingTrajectory, raibert_foothold
from robot_stack.locomotion.footholds import command_velocity_world
from robot_stack.locomotion.gait_settings import GaitSettings, base_velocity_problem, read_gait_settings
from robot_stack.scenarios.b1_z1.rigid_body import interpolate
from robot_stack.scenarios.b1_z1.settings import WalkingSettings
from robot_stack.wbc.plan import FOOT_NAMES

N_FEET = len(FOOT_NAMES)


def gait_path(name: str) -> Path:
    """configs/gaits/<name>.toml for a bare name, else the path as given."""
    if "/" in name or name.endswith(".toml"):
        return Path(name)
    return repo_configs_dir() / "gaits" / f"{name}.toml"


def load_gait(walking: WalkingSettings, mpc_stage_s: float) -> GaitSettings:
    """The gait of [walking] (its file with walking.gait_overrides), checked against the MPC stage
    (s) and walking.base_velocity: a ConfigError naming the gait file's key, or walking.gait."""
    path = gait_path(walking.gait)
    if not path.is_file():
        known = sorted(p.stem for p in (repo_configs_dir() / "gaits").glob("*.toml"))
        raise ConfigError(f"walking.gait: no gait file {path} (known gaits: {known})")
    cfg = Config.load(path)
    if walking.gait_overrides:
        cfg = cfg.with_overrides(list(walking.gait_overrides))
    gait = read_gait_settings(cfg.table("gait"), mpc_stage_s=mpc_stage_s)
    if tuple(gait.feet) != FOOT_NAMES:
        raise ConfigError(f"{path}: key 'gait.feet' must be {list(FOOT_NAMES)} (the WBC's leg order)")
    problem = base_velocity_problem(gait, walking.base_velocity)
    if problem is not None:
        key, text = problem
        raise ConfigError(f"walking.base_velocity: {text} (key 'gait.{key}' of {path})")
    return gait


@dataclass
class HorizonFeet:
    """The walking parameters of one MPC tick: stance (N+1, 4) 0/1, feet (N+1, 12) m world,
    foot-force reference u_ref_feet (N+1, 12) N, base reference (N+1, 12), and the footholds
    (4, 3) m of each foot's current or next swing."""

    stance: np.ndarray
    feet: np.ndarray
    u_ref_feet: np.ndarray
    base_ref: np.ndarray
    footholds: np.ndarray


class Walking:
    """The gait of a run: schedule, footholds over the MPC horizon, swing-foot targets."""

    def __init__(self, walking: WalkingSettings, gait: GaitSettings, feet0_world: np.ndarray,
                 base0: np.ndarray, total_weight_n: float, fz_floor_n: float, gravity_m_s2: float) -> None:
        """feet0_world (4, 3) m and base0 (12,) (rigid_body.base_vector) of the start posture:
        the nominal footprint; total_weight_n (N) the weight the stance feet share; fz_floor_n
        (N) a swing foot's force reference (the OCP's normal-force floor, where its masked
        force rests at no cost)."""
        self.settings = walking
        self.gait = gait
        self.schedule = ContactSchedule(gait)
        self.walks = gait.walks
        if self.walks:
            self.schedule.start(walking.start_s)
            if math.isfinite(walking.stop_s):
                self.schedule.stop(walking.stop_s)
        yaw0 = float(base0[5])
        c, s = math.cos(-yaw0), math.sin(-yaw0)
        rel = np.asarray(feet0_world, float).reshape(N_FEET, 3) - base0[0:3]
        self.footprint_base = np.column_stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1], rel[:, 2]])
        self.ground_z = float(np.mean(np.asarray(feet0_world, float).reshape(N_FEET, 3)[:, 2]))
        self.base0 = np.asarray(base0, float).copy()
        self.total_weight_n = float(total_weight_n)
        self.fz_floor_n = float(fz_floor_n)
        self.gravity = float(gravity_m_s2)
        self._liftoff_pos = np.asarray(feet0_world, float).reshape(N_FEET, 3).copy()
        self._was_stance = np.ones(N_FEET, dtype=bool)
        self.footholds = np.asarray(feet0_world, float).reshape(N_FEET, 3).copy()

    # -- base reference ---------------------------------------------------------------
    def base_reference(self, times: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Base reference (len(times), 12) at times (s): the anchor pose (12,) standing still,
        then moving with the commanded velocity from the first lift-off to the stop."""
        ref = np.tile(np.asarray(anchor, float), (len(times), 1))
        ref[:, 6:12] = 0.0
        vx, vy, wz = self.settings.base_velocity
        if not self.walks or (vx == 0.0 and vy == 0.0 and wz == 0.0):
            return ref
        t_start = self.schedule.intervals[0][0]
        t_stop = self.settings.stop_s
        moving = (np.asarray(times) >= t_start) & (np.asarray(times) < t_stop)
        tau = np.clip(np.asarray(times, float), t_start, t_stop) - t_start   # s moved so far
        yaw0 = float(anchor[5])
        yaw = yaw0 + wz * tau
        if abs(wz) > 1e-12:   # the heading-frame velocity integrated along the turn
            dx = (vx * (np.sin(yaw) - math.sin(yaw0)) + vy * (np.cos(yaw) - math.cos(yaw0))) / wz
            dy = (-vx * (np.cos(yaw) - math.cos(yaw0)) + vy * (np.sin(yaw) - math.sin(yaw0))) / wz
        else:
            v = command_velocity_world(vx, vy, yaw0)
            dx, dy = v[0] * tau, v[1] * tau
        ref[:, 0] += dx
        ref[:, 1] += dy
        ref[:, 5] = yaw
        for k in np.flatnonzero(moving):
            ref[k, 6:8] = command_velocity_world(vx, vy, yaw[k])
            ref[k, 11] = wz
        return ref

    # -- MPC side ---------------------------------------------------------------------
    def foothold(self, base_at_touchdown: np.ndarray, v_world: np.ndarray, i: int) -> np.ndarray:
        """Foot i's foothold (3,) m for a touch-down with the base reference at base_at_touchdown (12,)."""
        yaw = float(base_at_touchdown[5])
        c, s = math.cos(yaw), math.sin(yaw)
        r = self.footprint_base[i]
        offset = np.array([c * r[0] - s * r[1], s * r[0] + c * r[1], 0.0])
        fh = self.gait.foothold
        v_cmd = base_at_touchdown[6:8]
        height = max(float(base_at_touchdown[2]) - self.ground_z, 1e-3)
        cp = fh is not None and fh.capture_point
        return raibert_foothold(base_at_touchdown[0:3], offset, np.asarray(v_world, float)[:2], v_cmd,
                                float(base_at_touchdown[11]), self.gait.stance_s, fh.k_v_s if fh else 0.0,
                                ground_height_m=self.ground_z, base_height_m=height if cp else None,
                                gravity_m_s2=self.gravity if cp else None)

    def horizon(self, t: float, node_times: np.ndarray, feet_now: np.ndarray, v_world: np.ndarray,
                anchor: np.ndarray) -> HorizonFeet:
        """The walking parameters of a tick at t (s) for the MPC's nodes node_times (N+1,) s
        (absolute), the measured feet (12,) m, base velocity (3,) m/s world and the base
        reference's anchor (12,)."""
        nodes = np.asarray(node_times, float)
        n = nodes.size
        dt = nodes[1] - nodes[0]
        base_ref = self.base_reference(nodes, anchor)
        feet_now = np.asarray(feet_now, float).reshape(N_FEET, 3)
        if not self.walks:
            stance = np.ones((n, N_FEET))
        else:
            stance = self.schedule.stage_stance(np.append(nodes, nodes[-1] + dt)).astype(float)
        state = self.schedule.state(t)
        feet = np.empty((n, N_FEET, 3))
        footholds = feet_now.copy()
        for i in range(N_FEET):
            td = state.next_touchdown_s[i]
            pos = feet_now[i] if state.stance[i] else None
            next_fh = None
            for k in range(n):
                # the next touch-down at or before this stage's node (to half a stage): switch to its foothold
                while math.isfinite(td) and td <= nodes[k] + 0.5 * dt:
                    ref_td = self._interpolate(base_ref, nodes, td)
                    pos = self.foothold(ref_td, v_world, i)
                    if next_fh is None:
                        next_fh = pos
                    td = self._touchdown_after(i, td)
                if pos is None:   # in swing with its touch-down beyond the horizon's first stage
                    ref_td = self._interpolate(base_ref, nodes, td) if math.isfinite(td) else base_ref[-1]
                    pos = self.foothold(ref_td, v_world, i)
                feet[k, i] = pos
            if next_fh is None and math.isfinite(td):
                next_fh = self.foothold(self._interpolate(base_ref, nodes, td), v_world, i)
            if next_fh is not None:
                footholds[i] = next_fh
        self.footholds = footholds
        n_stance = np.maximum(stance.sum(axis=1), 1.0)
        u_ref = np.zeros((n, N_FEET, 3))
        u_ref[:, :, 2] = np.where(stance > 0.5, (self.total_weight_n / n_stance)[:, None], self.fz_floor_n)
        return HorizonFeet(stance, feet.reshape(n, 12), u_ref.reshape(n, 12), base_ref, footholds)

    def _touchdown_after(self, i: int, td: float) -> float:
        """Foot i's touch-down after the one at td (s): one period later if that swing's lift-off
        lies in a walking interval (the schedule's rule), else none (inf)."""
        nxt = td + self.gait.period_s
        return nxt if self.schedule.walking(nxt - self.gait.swing_s) else math.inf

    @staticmethod
    def _interpolate(traj: np.ndarray, times: np.ndarray, t: float) -> np.ndarray:
        """traj's rows (on the uniform grid `times`) linearly at t, held beyond its ends."""
        return interpolate(traj, (t - times[0]) / (times[1] - times[0]))

    # -- WBC side ---------------------------------------------------------------------
    def swing_targets(self, t: float, feet_now: np.ndarray, footholds: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(stance (4,) bool, foot position (4, 3) m, velocity (4, 3) m/s, acceleration (4, 3)
        m/s^2) at t (s): stance feet where they are (zero rate), swing feet on their curve from
        the lift-off position (the measured foot at the first tick of the swing) to `footholds`
        (4, 3) (default: the last `horizon`'s) at the height of the stance feet now (the ground
        as the state given sees it: an estimate a few mm off in height moves the touch-down with it)."""
        feet_now = np.asarray(feet_now, float).reshape(N_FEET, 3)
        targets = self.footholds if footholds is None else np.asarray(footholds, float).reshape(N_FEET, 3)
        state = self.schedule.state(t)
        pos, vel, acc = feet_now.copy(), np.zeros((N_FEET, 3)), np.zeros((N_FEET, 3))
        depth = np.array([0.0, 0.0, self.gait.touchdown_depth_m])
        if state.stance.any():   # the ground where the stance feet are, in the frame of the state given
            targets = targets.copy()
            targets[:, 2] = float(np.mean(feet_now[state.stance, 2]))
        for i in range(N_FEET):
            if state.stance[i]:
                continue
            if self._was_stance[i]:
                self._liftoff_pos[i] = feet_now[i]
            curve = SwingTrajectory(self._liftoff_pos[i], targets[i] - depth, self.gait.swing_s,
                                    self.gait.swing_height_m, self.gait.swing_xy_delay)
            pos[i], vel[i], acc[i] = curve.at_phase(float(state.phase[i]))
        self._was_stance = state.stance.copy()
        return state.stance, pos, vel, acc


def make_walking(settings, planner, q0: np.ndarray) -> Walking | None:
    """The Walking of a scenario's [walking] for `planner` (an ObjectPlanner) from the start
    posture q0 (26,), or None for a gait that does not walk (the planner then stands as before)."""
    if not load_gait(settings.walking, planner.dt).walks:
        return None
    u_ref = planner.ocp.parameter_block("u_ref").default
    return walking_at(settings, planner.model, planner.foot_ids, q0, planner.dt, float(np.sum(u_ref[2:12:3])))


def walking_at(settings, model, foot_ids: list[int], q0: np.ndarray, mpc_stage_s: float,
               total_weight_n: float) -> Walking | None:
    """The Walking of [walking] for the Pinocchio model (its foot frames foot_ids) from the start
    posture q0, the MPC stage (s) and the weight the stance feet share (N; only the MPC's
    horizon uses it); None for a gait that does not walk. Every node of a set builds the same
    schedule from the same settings: the gait is a function of the clock."""
    from robot_stack.scenarios.b1_z1.rigid_body import base_state

    gait = load_gait(settings.walking, mpc_stage_s)
    if not gait.walks:
        return None
    x0, feet0, _ = base_state(model, model.createData(), q0, np.zeros(model.nv), foot_ids)
    return Walking(settings.walking, gait, feet0.reshape(N_FEET, 3), x0, total_weight_n,
                   settings.bounds.fz_min_n, settings.model.gravity_m_s2)


def feet_positions(model, data, foot_ids: list[int], q: np.ndarray) -> np.ndarray:
    """(4, 3) m, the feet in world at the Pinocchio configuration q (forward kinematics into data)."""
    import pinocchio as pin

    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[i].translation for i in foot_ids])
