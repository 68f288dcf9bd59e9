"""The demo's 400 Hz controller: a small proxsuite QP that tracks the plan within actuator and track limits.

Decision variables z = [cart accel (m/s^2), pole accel (rad/s^2), force (N)]:

    minimise   w_force (u - u_des)^2 + w_accel |qdd|^2
    subject to M(q) qdd - [u, 0] = -h(q, qd)                  (rigid-body dynamics)
               -force_max <= u <= force_max
               a_min <= cart accel <= a_max                    (stop before the track ends
                                                                within `braking_time_s`)

with u_des = u_ref(t) - K (x_hat - x_ref(t)) from the plan (linear interpolation between
knots). The QP object, its matrices and the warm start are allocated once. Fallbacks: no
fresh estimate -> zero force; no fresh plan -> hold the current cart position with the
node's own LQR gain; a QP that does not solve -> u_des clipped to the force limit.
"""

from __future__ import annotations

import math

import numpy as np

from robot_stack.config import Config
from robot_stack.demo_process_set.cartpole_dynamics import linearise_upright, load_cartpole_params, lqr_continuous
from robot_stack.demo_process_set.messages import PLAN, STATE_ESTIMATE
from robot_stack.proxsuite_variant import proxsuite
from robot_stack.runtime.messages import Message
from robot_stack.schemas.cartpole import FORCE_COMMAND


class CartPoleQpTracker:
    INPUTS = {"estimate": STATE_ESTIMATE, "plan": PLAN}
    OUTPUTS = {"force": FORCE_COMMAND}
    STAMP_FROM = "estimate"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.p, _ = load_cartpole_params(params.string("model"))
        self.w_force = params.positive("w_force")
        self.w_accel = params.positive("w_accel")
        self.braking_time = params.positive("braking_time_s")
        self.track_margin = params.number("track_margin", min=0.0)
        a, b = linearise_upright(self.p)
        self.k_fallback = lqr_continuous(a, b, np.diag(params.vector("fallback_q_diag", length=4)),
                                         np.array([[params.positive("fallback_r")]]))
        dense = proxsuite.proxqp.dense
        self.qp = dense.QP(3, 2, 2)
        self.qp.settings.eps_abs = params.positive("eps_abs")
        self.qp.settings.max_iter = params.integer("max_iter", min=1)
        self.qp.settings.verbose = False
        self.qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self.h = np.diag([2 * self.w_accel, 2 * self.w_accel, 2 * self.w_force])
        self.g = np.zeros(3)
        self.a_eq = np.zeros((2, 3))
        self.b_eq = np.zeros(2)
        self.c_in = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
        self.l_in = np.zeros(2)
        self.u_in = np.zeros(2)
        self._fill(np.zeros(4), 0.0)
        self.qp.init(self.h, self.g, self.a_eq, self.b_eq, self.c_in, self.l_in, self.u_in)
        self._solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        self.force = 0.0
        self.u_des = 0.0
        self.fallback = 0.0
        self.qp_failures = 0

    def _fill(self, x, u_des: float) -> None:
        """The QP's dynamics rows M(q) qdd - [u, 0] = -h(q, qd) and limits at state x (floats,
        the same numbers as cartpole_dynamics.mass_matrix / bias_forces: this runs at 400 Hz)."""
        p = self.p
        theta, xdot, thetadot = float(x[1]), float(x[2]), float(x[3])
        s, c = math.sin(theta), math.cos(theta)
        mc = p.pole_mass * p.pole_com * c
        a_eq, b_eq = self.a_eq, self.b_eq
        a_eq[0, 0] = p.cart_mass + p.pole_mass
        a_eq[0, 1] = mc
        a_eq[1, 0] = mc
        a_eq[1, 1] = p.pole_mass * p.pole_com ** 2 + p.pole_inertia
        a_eq[0, 2] = -1.0
        b_eq[0] = -(-p.pole_mass * p.pole_com * s * thetadot ** 2 + p.cart_damping * xdot)
        b_eq[1] = -(-p.pole_mass * p.gravity * p.pole_com * s + p.pole_damping * thetadot)
        self.g[2] = -2 * self.w_force * u_des
        fmax = p.force_max
        self.l_in[0], self.u_in[0] = -fmax, fmax
        limit = p.track_half_length - self.track_margin
        tb = self.braking_time
        x0 = float(x[0])
        lo = 2.0 * (-limit - x0 - xdot * tb) / tb ** 2
        hi = 2.0 * (limit - x0 - xdot * tb) / tb ** 2
        if lo > hi:
            lo = hi = 0.5 * (lo + hi)
        self.l_in[1], self.u_in[1] = lo, hi

    def reference(self, t: float, plan: Message) -> tuple[list[float], float]:
        """(x_ref, u_ref) of the plan at time t (linear interpolation between knots, held at the ends)."""
        x_ref, u_ref = plan["x_ref"], plan["u_ref"]
        s = (t - float(plan["t0"][0])) / float(plan["dt"][0])
        k = min(max(math.floor(s), 0), len(u_ref) - 1)
        w = min(max(s - k, 0.0), 1.0)
        a, b = x_ref[k].tolist(), x_ref[k + 1].tolist()
        return [(1 - w) * ai + w * bi for ai, bi in zip(a, b)], float(u_ref[k, 0])

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        est, plan = inputs.get("estimate"), inputs.get("plan")
        if est is None:
            self.force, self.fallback = 0.0, 1.0
            return {"force": {"force": np.array([0.0])}}
        x = est["x_hat"].tolist()
        if plan is not None:
            x_ref, u_ref = self.reference(t, plan)
            gain = plan["K"][0].tolist()
            self.fallback = 0.0
        else:
            x_ref, u_ref = [x[0], 0.0, 0.0, 0.0], 0.0
            gain = self.k_fallback[0].tolist()
            self.fallback = 1.0
        self.u_des = u_ref - sum(gi * (xi - ri) for gi, xi, ri in zip(gain, x, x_ref))
        self._fill(x, self.u_des)
        self.qp.update(g=self.g, A=self.a_eq, b=self.b_eq, l=self.l_in, u=self.u_in, update_preconditioner=False)
        self.qp.solve()
        force = float(self.qp.results.x[2])
        if self.qp.results.info.status != self._solved or not math.isfinite(force):
            self.qp_failures += 1
            force = min(max(self.u_des, -self.p.force_max), self.p.force_max)
        self.force = force
        return {"force": {"force": np.array([force])}}

    def scalars(self) -> dict[str, float]:
        return {"force": self.force, "u_des": self.u_des, "plan_fallback": self.fallback,
                "qp_failures": float(self.qp_failures)}
