"""`WholeBodyController`: the 400 Hz whole-body QP node object for B1 + Z1.

`step(t, q, v, plan) -> tau`: q (nq,), v (nv,) in Pinocchio's convention (free-flyer
q[3:7] = quat_xyzw, v[0:6] = local base twist), t in s (the caller's clock: the object
has none). tau (n_joints,) N m in the model's joint order (`joint_names`, = the plant's
`input_names`), gripper joint last. `gripper_command` is the plan's gripper set-point.

Per tick: the plan packed into the QP function's parameter vector (WholeBodyPlan.pack,
which also finds what is wrong with it); with self-collision on, the joint placements
(Pinocchio's forwardKinematics) and the coal distances, which pick the self-collision
rows' pairs and witness points; one call of the generated QP-data function
(robot_stack.wbc.qp_data: the model terms at (q, v), every task's and constraint's rows,
H and g, written into the QP's buffers); one warm-started dense proxsuite solve (cold
retry on failure, then a cold solve without the torque-limit and joint-position rows, the
torques clipped to their limits: `limit_relaxations`); tau from the actuated dynamics rows (tau = C_tau x + h_j).

Fallback (PostureHold: joint PD toward the last posture the QP controlled, plus the arm
joints' gravity torques, exact for the arm rows) when: no plan ("no_plan"), a plan with
non-finite or ill-shaped fields or a non-unit quaternion ("invalid_plan"), a plan older
than `plan.max_age` ("stale_plan"; a plan stamped in the future is used), or a failed QP
("qp_failed"). Every fallback tick is counted in `fallback_counts[reason]`.

Wrong shapes or non-finite values of q, v or t, or a base quaternion in q off unit norm
by more than 1e-3 (smaller errors are normalised), are caller bugs: ValueError.

Read after a step: `status` (WbcStatus of the last tick: mode, reason, detail, proxsuite
status, iterations, cold restart, constraint violation, plan age, closest self-collision
distance, timings), `fallback_counts`, `fallback_ticks`, `qp_solves`, `cold_restarts`,
`tau`; of the last successful solve: `a` (nv,), `contact_forces_world` (4, 3) N,
`ee_force_on_robot_world` (3,) N, `gripper_command` rad.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from robot_stack.codegen import CodegenOptions
from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.wbc.configuration import WbcConfiguration, model_fingerprint
from robot_stack import codegen
from robot_stack.wbc.bound_function import BoundFunction
from robot_stack.wbc.constraints import (N_BASE, FloatingBaseDynamics, FrictionPyramids, JointPositionLimits,
                                         StanceContacts, TorqueLimits, check_stack_order, solution_function)
from robot_stack.wbc.fallback import PostureHold
from robot_stack.wbc.plan import FOOT_NAMES, N_FEET, WholeBodyPlan
from robot_stack.wbc.qp_data import QpData
from robot_stack.wbc.qp_layout import QP_INFINITY, QpLayout
from robot_stack.wbc.qp_solver import SolveResult, WholeBodyQP
from robot_stack.wbc import tasks as T

FALLBACK_REASONS = ("no_plan", "invalid_plan", "stale_plan", "qp_failed")
_STATE_QUAT_TOLERANCE = 1e-3  # |norm - 1| of q's base quaternion accepted (then normalised)


def default_config_path(robot_name: str = "b1_z1"):
    return repo_configs_dir() / "wbc" / f"{robot_name}.toml"


@dataclass
class WbcTimings:
    """Compute time of the last tick, s: `pinocchio` what is left to Pinocchio (with
    self-collision on: the joint placements, the coal distance queries and the choice of the
    rows' pairs; 0 with it off), `build` the QP data (the generated function: model terms,
    every row, H, g), `solve` proxsuite (warm solve, cold retry, the violation check),
    `total` the whole step."""

    pinocchio: float = 0.0
    build: float = 0.0
    solve: float = 0.0
    total: float = 0.0


@dataclass
class WbcStatus:
    """What the last tick did."""

    mode: str = "none"                 # "qp" | "fallback" | "none" (before the first step)
    reason: str = ""                   # fallback reason (FALLBACK_REASONS) or ""
    detail: str = ""                   # human-readable cause
    qp_status: str = ""                # proxsuite status name ("" when no QP ran)
    qp_iterations: int = 0
    cold_restart: bool = False
    max_violation: float = 0.0         # largest constraint violation of the QP solution
    plan_age: float = float("nan")     # s, t - plan.stamp
    min_collision_distance: float = float("inf")  # m, over the candidate pairs
    timings: WbcTimings = field(default_factory=WbcTimings)


class WholeBodyController:
    """Weighted whole-body QP with fallback (see module docstring)."""

    def __init__(self, config: Config | None = None, model: pin.Model | None = None) -> None:
        from robot_stack.models.robots import robot

        cfg = config if config is not None else Config.load(default_config_path())
        self.config = cfg
        robot_name = cfg.string("robot")
        self.model = model if model is not None else robot(robot_name)
        m = self.model
        frames = cfg.table("frames")
        self.feet = list(frames.get("feet", type=list))
        if tuple(self.feet) != FOOT_NAMES:
            raise ConfigError(f"{cfg.source}: key 'frames.feet' must be {list(FOOT_NAMES)} (WholeBodyPlan's order)")
        self.ee_frame = frames.string("end_effector")
        codegen_options = CodegenOptions.from_config(cfg.table("codegen", {}))
        self.cfg_pin = WbcConfiguration(m, frames.string("base"), self.feet + [self.ee_frame], codegen_options)
        check_stack_order(self.cfg_pin.point_frames, self.feet, self.ee_frame)
        self.layout = QpLayout(m.nv, N_FEET)
        L = self.layout

        # joints: names, q/v indices (all 1-DoF after the free-flyer)
        self.joint_names = tuple(m.names[2:])
        if m.joints[1].shortname() != "JointModelFreeFlyer" or m.nv - N_BASE != len(self.joint_names):
            raise ValueError("the whole-body controller needs a free-flyer root and 1-DoF joints")
        q_idx = {n: m.joints[m.getJointId(n)].idx_q for n in self.joint_names}
        v_idx = {n: m.joints[m.getJointId(n)].idx_v for n in self.joint_names}
        arm = list(frames.get("arm_joints", type=list))
        gripper = frames.string("gripper_joint")
        for n in arm + [gripper]:
            if n not in q_idx:
                raise ConfigError(f"{cfg.source}: joint {n!r} (frames) is not in the model")
        legs = [n for n in self.joint_names if n not in arm and n != gripper]
        self._q_joints = np.array([q_idx[n] for n in self.joint_names])
        self._v_joints = np.array([v_idx[n] for n in self.joint_names])

        # tasks
        tk = cfg.table("tasks")
        b = tk.table("base")
        self.base_task = T.BasePoseTask(L, b.number("weight_position", min=0.0), b.number("weight_orientation", min=0.0),
                                        b.number("kp_position", min=0.0), b.number("kd_position", min=0.0),
                                        b.number("kp_orientation", min=0.0), b.number("kd_orientation", min=0.0))
        a = tk.table("arm")
        self.arm_task = T.ArmJointTask(L, [q_idx[n] for n in arm], [v_idx[n] for n in arm],
                                       a.number("weight", min=0.0), a.number("kp", min=0.0), a.number("kd", min=0.0))
        g = tk.table("gripper")
        self.gripper_task = T.GripperTask(L, [q_idx[gripper]], [v_idx[gripper]], g.number("weight", min=0.0),
                                          g.number("kp", min=0.0), g.number("kd", min=0.0))
        p = tk.table("posture")
        nominal = p.table("joint_q")
        self.posture_task = T.PostureTask(L, self._q_joints, self._v_joints,
                                          [nominal.number(n) for n in self.joint_names],
                                          [self.joint_names.index(n) for n in legs],
                                          p.number("weight", min=0.0), p.number("kp", min=0.0), p.number("kd", min=0.0))
        e = tk.table("end_effector")
        self.ee_task = T.EndEffectorPositionTask(L, self.ee_frame, e.number("weight", min=0.0),
                                                 e.number("kp", min=0.0), e.number("kd", min=0.0))
        sw = tk.table("swing_foot")
        self.swing_task = T.SwingFootTask(L, self.feet, sw.number("weight", min=0.0), sw.number("kp", min=0.0),
                                          sw.number("kd", min=0.0))
        self.contact_force_task = T.ContactForceTask(L, tk.table("contact_force").number("weight", min=0.0))
        self.ee_force_task = T.EndEffectorForceTask(L, tk.table("ee_force").number("weight", min=0.0))
        self.regularisation = T.AccelerationRegularisation(L, tk.table("regularisation").positive("acceleration_weight"))
        self.tasks: list[T.Task] = [self.base_task, self.arm_task, self.gripper_task, self.posture_task, self.ee_task,
                                    self.swing_task, self.contact_force_task, self.ee_force_task, self.regularisation]

        # constraints
        sc_cfg = cfg.table("self_collision")
        self.self_collision_enabled = bool(sc_cfg.get("enabled", type=bool))
        n_sc = sc_cfg.integer("max_rows", min=1) if self.self_collision_enabled else 0
        n_eq = N_BASE + 3 * N_FEET
        n_fric = FrictionPyramids.ROWS_PER_FOOT * N_FEET
        n_tau = m.nv - N_BASE
        lim = cfg.table("limits")
        self.position_limits = None
        if bool(lim.get("position_limits", type=bool)):
            q_lo, q_hi = m.lowerPositionLimit[self._q_joints], m.upperPositionLimit[self._q_joints]
            margin = lim.number("position_margin_rad", min=0.0)
            if np.any(q_hi - q_lo <= 2.0 * margin):
                raise ConfigError(f"{cfg.source}: key 'limits.position_margin_rad' = {margin} leaves no range of "
                                  f"joint {self.joint_names[int(np.argmin(q_hi - q_lo))]}")
            self.position_limits = JointPositionLimits(L, self._q_joints, self._v_joints, q_lo, q_hi, margin,
                                                       lim.positive("position_horizon_s"),
                                                       lim.positive("position_max_acceleration"),
                                                       keep=self.posture_task.q_nominal,
                                                       free_rest_stops=bool(lim.get("position_free_rest_stops",
                                                                                    type=bool)))
        n_pos = 0 if self.position_limits is None else self.position_limits.n_rows
        s = cfg.table("solver")
        self.qp = WholeBodyQP(L.n_x, n_eq, n_fric + n_tau + n_pos + n_sc, s.positive("eps_abs"),
                              s.integer("max_iter", min=1), s.positive("feasibility_tolerance"), codegen_options)
        qp = self.qp
        self.dynamics = FloatingBaseDynamics(L, self.feet, self.ee_frame)
        self.contacts = StanceContacts(L, self.feet)
        c = cfg.table("contact")
        #: the position-limit rows of C (empty with them off), after friction and torque rows
        self.position_rows = slice(n_fric + n_tau, n_fric + n_tau + n_pos)
        r2 = n_fric + n_tau + n_pos                    # the self-collision rows start here (last)
        self.friction = FrictionPyramids(L, c.positive("mu"), c.number("fz_min", min=0.0), c.positive("fz_max"))
        scale = lim.positive("torque_limit_scale")
        self.tau_max = np.asarray(m.effortLimit[N_BASE:], dtype=float) * scale
        self._tau_min = -self.tau_max
        self.torque_limits = TorqueLimits(L, self.feet, self.ee_frame, self.tau_max)
        self.self_collision = None
        if self.self_collision_enabled:
            self.self_collision = _build_self_collision(m, sc_cfg, L, qp.C[r2:], qp.l[r2:], qp.u[r2:])
        self.constraints = [self.dynamics, self.contacts, self.friction, self.torque_limits]
        inequalities = [self.friction, self.torque_limits]
        if self.position_limits is not None:
            self.constraints.append(self.position_limits)
            inequalities.append(self.position_limits)
        if self.self_collision is not None:
            self.constraints.append(self.self_collision)
            inequalities.append(self.self_collision)
        # the QP's data as one generated function
        self.qp_data = QpData(self.cfg_pin, L, self.tasks, [self.dynamics, self.contacts], inequalities,
                              self.torque_limits, qp, codegen_options, self._qp_data_key(codegen_options))
        # what a solution gives: tau = clip(C_tau x + h_j) (C_tau: the torque-limit rows), a, forces
        n_j = len(self.joint_names)
        self.tau, self.tau_qp, self.a = np.zeros(n_j), np.zeros(n_j), np.zeros(m.nv)
        self.contact_forces_world, self.ee_force_on_robot_world = np.zeros((N_FEET, 3)), np.zeros(3)
        self._solution = BoundFunction(codegen.load_function(solution_function(L), codegen_options),
                                       [qp.x, qp.C[self.qp_data.torque_rows], self.qp_data.tau_offset,
                                        self._tau_min, self.tau_max],
                                       [self.tau_qp, self.a, self.contact_forces_world, self.ee_force_on_robot_world])

        # fallback (clipped to the model's own limits, not the QP's scaled ones)
        f = cfg.table("fallback")
        is_leg = np.array([n in legs for n in self.joint_names])
        kp = np.where(is_leg, f.number("kp_leg", min=0.0), f.number("kp_arm", min=0.0))
        kd = np.where(is_leg, f.number("kd_leg", min=0.0), f.number("kd_arm", min=0.0))
        per_joint = f.table("per_joint", {})
        for name in per_joint.keys():
            if name not in self.joint_names:
                raise ConfigError(f"{cfg.source}: key 'fallback.per_joint.{name}' names no joint of the model")
            kp[self.joint_names.index(name)], kd[self.joint_names.index(name)] = per_joint.vector(name, length=2)
        self.fallback = PostureHold(kp, kd, np.asarray(m.effortLimit[N_BASE:], dtype=float))
        self._fallback_gravity_rows = np.array([i for i, n in enumerate(self.joint_names) if n not in legs]) \
            if bool(f.get("arm_gravity_compensation", type=bool)) else np.zeros(0, dtype=int)
        self.max_plan_age = cfg.table("plan").positive("max_age")
        self.total_mass = float(pin.computeTotalMass(m))
        self.gravity = float(np.linalg.norm(m.gravity.linear))
        self._leg_q = np.array([q_idx[n] for n in legs])
        self._arm_q = np.array([q_idx[n] for n in arm])
        self._gripper_q = q_idx[gripper]
        self.reset()

    def _qp_data_key(self, options: CodegenOptions) -> str | None:
        """The key of the QP-data function's compiled library (codegen.keyed_library): the source
        files its graph is written in, the model, the whole config and the self-collision pairs.
        None with codegen off."""
        if not options.codegen:
            return None
        package = Path(__file__).parent
        sources = [*sorted(package.glob("*.py")), *sorted((package.parent / "models").glob("casadi_*.py")),
                   Path(codegen.__file__)]
        pairs = [] if self.self_collision is None else \
            [(p.joint_arm, p.joint_body) for p in self.self_collision.pairs]
        parts = [codegen.source_digest(sources), model_fingerprint(self.model),
                 json.dumps(self.config.to_dict(), sort_keys=True, default=str),
                 json.dumps({"frames": self.cfg_pin.point_frames, "base": self.cfg_pin.base_frame, "pairs": pairs})]
        return codegen.library_key(parts, options)

    @classmethod
    def from_config_file(cls, path=None, overrides: list[str] | tuple[str, ...] = ()) -> "WholeBodyController":
        """Build from configs/wbc/b1_z1.toml (or `path`) with `a.b=VALUE` overrides."""
        cfg = Config.load(path if path is not None else default_config_path())
        if overrides:
            cfg = cfg.with_overrides(list(overrides))
        return cls(cfg)

    def reset(self) -> None:
        """Forget the last good posture and zero the counters."""
        self.status = WbcStatus()
        self.fallback_counts = {r: 0 for r in FALLBACK_REASONS}
        self.ticks = 0
        self.qp_solves = 0
        self.cold_restarts = 0
        self.limit_relaxations = 0   # ticks solved without the torque and position rows (_solve_without_limit_rows)
        for buffer in (self.tau, self.tau_qp, self.a, self.contact_forces_world, self.ee_force_on_robot_world):
            buffer[:] = 0.0                            # in place: the solution function writes them
        self.gripper_command = 0.0
        self._q_good: np.ndarray | None = None
        self._in_fallback = False

    def warm_up(self, q: np.ndarray, ticks: int) -> None:
        """Solve the QP that holds configuration q (Pinocchio) still `ticks` times, warm and
        once cold, then forget all of it (reset(), fresh QP objects): the first ticks of a
        real-time run then find the code, the solver's memory and the caches in place (cold,
        the first QP tick costs several times the CPU of a later one). What the controller
        computes afterwards is what a new one would."""
        if ticks < 1:
            return
        plan = self.hold_plan(0.0, q)
        v = np.zeros(self.model.nv)
        for _ in range(ticks):
            self.step(0.0, q, v, plan)
        self.qp.solve_cold()
        self.qp.reset()
        self.reset()

    @property
    def fallback_ticks(self) -> int:
        """Total ticks spent in fallback."""
        return sum(self.fallback_counts.values())

    # -- helpers for callers -------------------------------------------------------------
    def hold_plan(self, stamp: float, q: np.ndarray, stance: np.ndarray | None = None) -> WholeBodyPlan:
        """A plan that holds configuration q (Pinocchio) still: its base pose, arm and legs,
        zero rates, the weight shared by the stance feet, no end-effector force."""
        q = self._check_vector("q", q, self.model.nq)
        stance = np.ones(N_FEET, dtype=bool) if stance is None else np.asarray(stance, dtype=bool)
        forces = np.zeros((N_FEET, 3))
        if stance.any():
            forces[stance, 2] = self.total_mass * self.gravity / int(stance.sum())
        return WholeBodyPlan(stamp=stamp, base_pos_world=q[0:3], base_quat_xyzw=q[3:7], arm_q=q[self._arm_q],
                             gripper_q=float(q[self._gripper_q]), contact_forces_world=forces, stance=stance,
                             leg_q=q[self._leg_q])

    @staticmethod
    def _check_vector(name: str, x, n: int) -> np.ndarray:
        arr = x if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
        # one dot product: NaN / inf anywhere (or |x| > 1e154, then checked entry by entry)
        if not math.isfinite(float(arr @ arr)) and not np.isfinite(arr).all():
            raise ValueError(f"{name} must be finite")
        return arr

    # -- the node ------------------------------------------------------------------------
    def step(self, t: float, q: np.ndarray, v: np.ndarray, plan: WholeBodyPlan | None) -> np.ndarray:
        """Joint torques (n_joints,) N m for state (q, v) at time t [s] following `plan`."""
        t0 = time.perf_counter()
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        q = self._check_vector("q", q, self.model.nq)
        v = self._check_vector("v", v, self.model.nv)
        quat = q[3:7]
        norm = math.sqrt(float(quat @ quat))
        if abs(norm - 1.0) > _STATE_QUAT_TOLERANCE:
            raise ValueError(f"q[3:7] (base quat_xyzw) must be a unit quaternion, norm {norm}")
        if norm != 1.0:
            q = q.copy()
            q[3:7] /= norm
        if plan is not None and not isinstance(plan, WholeBodyPlan):
            raise TypeError(f"plan must be a WholeBodyPlan or None, got {type(plan).__name__}")
        self.ticks += 1
        status = WbcStatus()
        reason, detail = "", ""
        if plan is None:
            reason, detail = "no_plan", "no plan received"
        else:
            problem = plan.pack(self.qp_data.plan)      # the QP function's parameters, checked
            status.plan_age = t - plan.stamp if math.isfinite(plan.stamp) else float("nan")
            if problem is not None:
                reason, detail = "invalid_plan", problem
            elif status.plan_age > self.max_plan_age:
                reason, detail = "stale_plan", f"plan age {status.plan_age:.4f} s > {self.max_plan_age} s"
        if not reason:
            result = self._solve(q, v, status)
            if not result.ok:
                reason = "qp_failed"
                detail = f"{result.status}, violation {result.max_violation:.3g}"
        if reason:
            tau = self._fallback(q, v, reason)
            status.mode, status.reason, status.detail = "fallback", reason, detail
        else:
            tau = self.tau_qp
            self._q_good = q[self._q_joints]
            self._in_fallback = False
            self.gripper_command = plan.gripper_q
            status.mode = "qp"
        self.tau[:] = tau
        status.timings.total = time.perf_counter() - t0
        self.status = status
        return self.tau.copy()

    def _solve(self, q: np.ndarray, v: np.ndarray, status: WbcStatus) -> SolveResult:
        """The QP at (q, v) for the plan already packed into qp_data.plan."""
        t0 = time.perf_counter()
        cp = self.cfg_pin
        cp.q[:] = q
        cp.v[:] = v
        sc = self.self_collision
        if sc is not None:                             # the rows' pairs and witness points
            cp.update_placements()
            sc.update(cp)
            status.min_collision_distance = sc.minimum_distance()
        t1 = time.perf_counter()
        self.qp_data.update()                          # model terms, H, g, A, b, C, l, u
        t2 = time.perf_counter()
        result = self.qp.solve()
        if not result.ok:
            result = self._solve_without_limit_rows(result)
        t3 = time.perf_counter()
        self.qp_solves += 1
        self.cold_restarts += int(result.cold_restart)
        status.qp_status, status.qp_iterations = result.status, result.iterations
        status.cold_restart, status.max_violation = result.cold_restart, result.max_violation
        timings = status.timings
        timings.pinocchio, timings.build, timings.solve = t1 - t0, t2 - t1, t3 - t2
        if result.ok:
            self._solution()                           # tau_qp, a, forces from qp.x
        return result

    def _solve_without_limit_rows(self, failed: SolveResult) -> SolveResult:
        """A QP found infeasible solved again without its torque-limit and joint-position rows:
        near a limit these bound accelerations from noisy rates and can conflict with the
        friction and contact rows (two stance feet carrying the robot). The tick then tracks its
        plan with its torques clipped to the limits (as every tick's are) rather than dropping
        to the posture hold; counted in `limit_relaxations`. The rows return at the next tick."""
        rows = [self.qp_data.torque_rows, self.position_rows]
        for r in rows:
            self.qp.l[r], self.qp.u[r] = -QP_INFINITY, QP_INFINITY
        result = self.qp.solve_cold()
        result.iterations += failed.iterations
        if not result.ok:
            return failed
        self.limit_relaxations += 1
        return result

    def _fallback(self, q: np.ndarray, v: np.ndarray, reason: str) -> np.ndarray:
        if not self._in_fallback:
            self.fallback.hold(self._q_good if self._q_good is not None else q[self._q_joints])
            self._in_fallback = True
        self.fallback_counts[reason] += 1
        tau_ff = np.zeros(len(self.joint_names))
        if len(self._fallback_gravity_rows):
            g = pin.computeGeneralizedGravity(self.model, self.cfg_pin.data, q)
            tau_ff[self._fallback_gravity_rows] = g[N_BASE:][self._fallback_gravity_rows]
        return self.fallback.torques(q[self._q_joints], v[self._v_joints], tau_ff)


def _build_self_collision(model: pin.Model, sc_cfg: Config, layout: QpLayout, C, l, u):
    from robot_stack.models.b1_z1_description import b1_z1_mjcf_path, example_robot_data_dir, robot_config
    from robot_stack.wbc.self_collision import SelfCollisionRows, srdf_disabled_pairs

    geometry = pin.buildGeomFromMJCF(model, str(b1_z1_mjcf_path()), pin.GeometryType.COLLISION)
    disabled = srdf_disabled_pairs(example_robot_data_dir() / robot_config("b1_z1").string("srdf"))
    return SelfCollisionRows(model, geometry, list(sc_cfg.get("arm_links", type=list)),
                             list(sc_cfg.get("body_links", type=list)), disabled, layout,
                             sc_cfg.integer("max_rows", min=1), sc_cfg.positive("d_influence"),
                             sc_cfg.number("d_safe", min=0.0), sc_cfg.positive("max_approach_speed"),
                             sc_cfg.positive("horizon"), C, l, u)
