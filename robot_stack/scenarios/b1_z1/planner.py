"""The RTI MPC of a B1 + Z1 manipulation scenario: one step per MPC tick from the measured state.

Per tick: the base state, feet and CoM offset from the Pinocchio state (rigid_body.py), the
object's part of the MPC state and of the reference (object_model.py), any object parameters
(e.g. the joint-torque maps at this q), K, then one RTI step. Before the first tick the OCP is
solved to convergence at the start posture (`warm_up_at_start`): a cold first RTI step takes
~35 QP iterations, a warm one ~4.

Two schemes: `step` sets the parameters from the measurement and prepares, then solves (the
lockstep loop's default). The real-time scheme `feedback` + `prepare_next` solves at once
the QP prepared after the previous tick (its feet, CoM offset, object parameters and K from
the previous measurement, its reference at the predicted time of this one) and prepares the
next QP after the plan has gone out; its first tick, with nothing prepared, is a `step`.

Walking (`walking`, a walking.Walking, set by the loop or node for a gait that walks): per
tick also the stance flags, the feet per stage (their footholds after each touch-down), the
foot forces' reference (the weight shared by the stance feet) and the base reference moving
with the commanded velocity. An object that allows it (`heading_frame`) is planned in the
heading frame of the base reference's yaw at the tick (heading_frame.py: the small-angle
rigid body stays valid while the robot turns through full circles); plans come out in
world axes.
"""

from __future__ import annotations

import time

import numpy as np

from robot_stack.learning.error_model import ErrorModel
from robot_stack.models import robot
from robot_stack.mpc import RTISolver, SolverOptions
from robot_stack.mpc.rti_solver import Plan
from robot_stack.scenarios.b1_z1.heading_frame import (continuous_rotation_vectors, from_heading, rotate_base_states,
                                                      rotate_vectors, to_heading)
from robot_stack.scenarios.b1_z1.object_model import ManipulatedObject
from robot_stack.scenarios.b1_z1.rigid_body import N_BASE, base_state, base_vector, foot_frame_ids, rigid_body


class ObjectPlanner:
    """The object's OCP under an RTISolver, with the per-tick parameters (feet, CoM, x_ref, K)."""

    def __init__(self, obj: ManipulatedObject, error_model: ErrorModel, q0: np.ndarray,
                 solver_options: SolverOptions) -> None:
        """The OCP's rigid body (mass, inertia) from the start posture q0 (26,)."""
        self.object = obj
        self.model = robot("b1_z1")
        self.data = self.model.createData()
        body, _ = rigid_body(self.model, q0)
        self.foot_ids = foot_frame_ids(self.model)
        self.ocp = obj.build_ocp(body, error_model, q0)
        self.solver = RTISolver(self.ocp, solver_options)
        self.dt = self.ocp.T / self.ocp.N
        self.n_stages = self.ocp.N + 1
        self.horizon_t = np.arange(self.n_stages) * self.dt
        self.stage_parameters: dict[str, np.ndarray] | None = None   # the object's blocks of the last step
        self.x_ref_base = np.zeros(N_BASE)
        self._prepared_next = False   # a QP prepared by prepare_next awaits its feedback
        # a cautious row's back-off (beta std per stage, set before every preparation), or None
        self.caution = obj.caution(self.ocp)
        self._caution_ms = 0.0
        self._caution_rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self.walking = None   # a walking.Walking for a gait that walks (set by the caller)
        self.heading = 0.0    # rad, yaw of the OCP's frame about world z (heading_frame.py; 0: the world)
        self._heading_parameter = any(b.name == "heading" for b in self.ocp.parameter_blocks)
        self.horizon_feet = None   # its HorizonFeet of the last tick
        self.set_origin(q0, np.zeros(self.model.nv), obj.start_object_state(q0)[0])

    def set_origin(self, q: np.ndarray, v: np.ndarray, object_q: np.ndarray) -> None:
        """Reference: the base pose of q standing still; the object's anchored at its measured position."""
        x_base, _, _ = base_state(self.model, self.data, q, v, self.foot_ids)
        self.x_ref_base = x_base.copy()
        self.x_ref_base[6:12] = 0.0
        self.object.set_origin(np.asarray(object_q, float))

    def reference(self, t: float) -> np.ndarray:
        """x_ref (N+1, nx) over the horizon from t (s)."""
        ref = np.empty((self.n_stages, self.ocp.nx))
        ref[:, N_BASE:] = self.object.reference(t + self.horizon_t)
        if self.walking is not None:
            base_ref = self.walking.base_reference(t + self.horizon_t, self.x_ref_base)
            base_ref = self.object.guided_base_reference(base_ref, ref[:, N_BASE:], self.x_ref_base)
            ref[:, :N_BASE] = base_ref
            ref[:, N_BASE:] = self.object.carried_reference(ref[:, N_BASE:], base_ref, self.x_ref_base)
        else:
            ref[:, :N_BASE] = self.x_ref_base
        return ref

    def attach_adapter(self, adapter) -> None:
        """The cautious back-off's P from now on: the adapter's posterior covariance (its blocks,
        read at every tick); nothing without a cautious row or an adapter."""
        if self.caution is not None and adapter is not None:
            self.caution.covariance = lambda: adapter.cov

    def caution_log(self) -> dict | None:
        """Per tick of a cautious run: t (s), the planned constrained state over the horizon and its
        back-off (n_ticks, N+1) in its units, the error's variance phi(z_0)' P phi(z_0) at the
        iterate's first stage (n_ticks, n_e), beta and dt; None without a cautious row."""
        if self.caution is None or not self._caution_rows:
            return None
        t, planned, backoff, var = zip(*self._caution_rows)
        return {"t": np.array(t), "planned": np.array(planned), "backoff": np.array(backoff),
                "error_var": np.array(var), "beta": self.caution.beta, "dt": self.dt}

    def _note_caution(self, t: float, plan: Plan) -> None:
        if self.caution is not None:
            self._caution_rows.append((t, plan.x[:, self.caution.state_index].copy(),
                                       self.solver.get_parameter(self.caution.parameter)[:, 0],
                                       np.array(self.caution.error_var, float)))

    def step(self, t: float, q: np.ndarray, v: np.ndarray, object_q: np.ndarray, object_v: np.ndarray,
             k: np.ndarray) -> tuple[Plan, np.ndarray]:
        """(Plan, x_ref) of one RTI step at t from the Pinocchio state (q, v) and the object's, with K = k."""
        return self._solve(self.solver.step, t, q, v, object_q, object_v, k)

    def feedback(self, t: float, q: np.ndarray, v: np.ndarray, object_q: np.ndarray, object_v: np.ndarray,
                 k: np.ndarray) -> tuple[Plan, np.ndarray]:
        """(Plan, x_ref) from the QP prepared by `prepare_next` (a `step` if none is prepared):
        only the measured state x0 enters now."""
        if not self._prepared_next:
            return self.step(t, q, v, object_q, object_v, k)
        self._prepared_next = False
        x0 = self._to_frame_state(self.object.mpc_state(base_vector(q, v), object_q, object_v))
        plan = self._to_world_plan(self.solver.feedback(x0, reuse_preparation=True))
        self._note_caution(t, plan)
        return plan, self.reference(t)

    def prepare_next(self, t_next: float, q: np.ndarray, v: np.ndarray, k: np.ndarray) -> float:
        """Set the parameters for the tick expected at t_next (s) from the latest state (q, v)
        and K, and prepare its QP; returns the preparation time in ms."""
        x_base, feet, com_offset = base_state(self.model, self.data, q, v, self.foot_ids)
        self._set_parameters(t_next, q, feet, com_offset, k, x_base)
        self._prepared_next = True
        return self.solver.prepare() + (self._caution_ms if self.caution is not None else 0.0)

    def warm_up_at_start(self, q0: np.ndarray, k: np.ndarray) -> Plan:
        """Re-anchor at the start posture q0 (at rest, the object at its start state) and solve the
        OCP there to convergence (no shift): the Plan. The caller re-anchors at the first measured state."""
        v0 = np.zeros(self.model.nv)
        obj_q, obj_v = self.object.start_object_state(q0)
        self.set_origin(q0, v0, obj_q)
        plan = self._solve(self.solver.solve_to_convergence, 0.0, q0, v0, obj_q, obj_v, k)[0]
        self._caution_rows.clear()
        return plan

    def _solve(self, solve, t, q, v, object_q, object_v, k) -> tuple[Plan, np.ndarray]:
        self._prepared_next = False
        x_base, feet, com_offset = base_state(self.model, self.data, q, v, self.foot_ids)
        ref = self._set_parameters(t, q, feet, com_offset, k, x_base)
        x0 = self._to_frame_state(self.object.mpc_state(x_base, object_q, object_v))
        plan = self._to_world_plan(solve(x0))
        plan.preparation_ms += self._caution_ms   # the back-off is part of this tick's preparation
        self._note_caution(t, plan)
        return plan, ref

    # -- the heading frame (heading_frame.py): a turning robot's OCP in the world turned by psi
    @property
    def _frame_rotation(self) -> np.ndarray | None:
        """R (3, 3) from world axes into the OCP's frame; None while the frame is the world's."""
        return None if self.heading == 0.0 else to_heading(self.heading)

    def _turn_frame(self, psi: float) -> None:
        """Plan in the heading frame of yaw psi (rad) from now on; the solver's iterate (in the
        previous frame) turned into it, so that the warm start stays where it was in the world."""
        if psi == self.heading:
            return
        R = to_heading(psi) @ from_heading(self.heading)
        plan = self.solver.plan()
        x, u = self._rotate_states(plan.x, R), plan.u.copy()
        u[:, 0:15] = rotate_vectors(u[:, 0:15], R)
        self.solver.set_initial_guess(x, u)
        self.heading = psi

    def _rotate_states(self, x: np.ndarray, R: np.ndarray) -> np.ndarray:
        x = np.array(x, float)
        out = x.copy()
        out[..., :N_BASE] = rotate_base_states(x[..., :N_BASE], R)
        out[..., N_BASE:] = self.object.rotate_object_states(x[..., N_BASE:], R)
        return out

    def _to_frame_state(self, x: np.ndarray) -> np.ndarray:
        """A world MPC state (or states (n, nx)) in the OCP's frame."""
        R = self._frame_rotation
        return x if R is None else self._rotate_states(x, R)

    def _to_world_plan(self, plan: Plan) -> Plan:
        """The solver's plan with its states and forces back in world axes (the plan itself in the world frame)."""
        R = self._frame_rotation
        if R is None:
            return plan
        plan.x = self._rotate_states(plan.x, R.T)
        plan.x[:, 3:6] = continuous_rotation_vectors(plan.x[:, 3:6])   # knots interpolated by the WBC
        plan.u = plan.u.copy()
        plan.u[:, 0:15] = rotate_vectors(plan.u[:, 0:15], R.T)
        return plan

    def _set_parameters(self, t: float, q: np.ndarray, feet: np.ndarray, com_offset: np.ndarray,
                        k: np.ndarray, x_base: np.ndarray) -> np.ndarray:
        """Every per-tick parameter of the OCP for a tick at t (s) from the measured feet (12,),
        CoM offset and base state x_base (12,); returns x_ref."""
        ref = self.reference(t)
        self.stage_parameters = self.object.stage_parameters(q, self.x_ref_base if self.walking is None
                                                             else ref[:, :N_BASE])
        s = self.solver
        for name, value in (self.stage_parameters or {}).items():
            s.set_parameter(name, value)
        if self.walking is not None:
            h = self.walking.horizon(t, t + self.horizon_t, feet, x_base[6:9], self.x_ref_base)
            self.horizon_feet = h
            u_ref = np.tile(self.ocp.parameter_block("u_ref").default, (self.n_stages, 1))
            u_ref[:, 0:12] = h.u_ref_feet
            s.set_parameter("stance", h.stance)
            s.set_parameter("u_ref", u_ref)
            feet = h.feet
            if self.object.heading_frame:
                self._turn_frame(float(ref[0, 5]))
        if self._heading_parameter:   # an object fixed in the world turns itself into the frame
            s.set_parameter("heading", self.heading)
        R = self._frame_rotation
        if R is not None:   # the heading frame: every world quantity of the OCP turned into it
            feet = rotate_vectors(feet, R)
            com_offset = R @ com_offset
            for name, value in self.object.rotate_stage_parameters(self.stage_parameters or {}, R).items():
                s.set_parameter(name, value)
        s.set_parameter("feet", feet)
        s.set_parameter("com_offset", com_offset)
        s.set_parameter("x_ref", ref if R is None else self._to_frame_state(ref))
        s.set_parameter("K", k)
        if self.caution is not None:   # beta std per stage at the iterate the preparation linearises at
            t0 = time.perf_counter()
            self.caution.update(s)
            self._caution_ms = (time.perf_counter() - t0) * 1e3
        return ref
