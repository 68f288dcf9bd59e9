"""The 400 Hz node between the 70 Hz MPC and the 1 kHz plant.

u(t) = u_plan(t) + K_lqr (x_plan(t) - x(t)), clipped to the torque limits, where
u_plan is the MPC's piecewise-constant planned input (its own discretisation, so no
interpolation error), x_plan(t) the planned state trajectory interpolated linearly
between shooting nodes, and K_lqr a fixed discrete LQR gain at the node's rate from the
nominal model linearised at the upright home posture.

Why this choice: the ballbot is open-loop unstable with a time constant of a few tens
of ms, so holding the MPC's first input for 14 ms between RTI updates lets the tilt
drift; a linear feedback around the plan corrects it at 400 Hz for ~1 us of numpy per
tick. The exact time-varying policy would be the QP's Riccati gains, which CasADi's
HPIPM plugin does not expose; a fixed LQR gain is a defensible stand-in because the
MPC keeps the base within a few degrees of upright (where the linearisation holds) and
the plan itself carries the large motions. An LQR from the same model
balances this plant on its own.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg

from robot_stack.mpc.rti_solver import Plan


def lqr_gain(f_qdd: ca.Function, x_eq: np.ndarray, u_eq: np.ndarray, Q: np.ndarray, R: np.ndarray,
             dt: float) -> np.ndarray:
    """Discrete LQR gain K (nu x nx), u = u_eq - K (x - x_eq), for x_dot = (v, qdd(q, v, u)).

    f_qdd(q, v, u) -> qdd; the continuous linearisation is discretised exactly (zero-order
    hold on u over dt seconds) before solving the Riccati equation.
    """
    n = x_eq.size // 2
    x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", u_eq.size)
    xdot = ca.vertcat(x[n:], f_qdd(x[:n], x[n:], u))
    jac = ca.Function("lin", [x, u], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    A, B = (np.array(m) for m in jac(x_eq, u_eq))
    nx, nu = A.shape[0], B.shape[1]
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = A * dt, B * dt
    E = scipy.linalg.expm(M)
    Ad, Bd = E[:nx, :nx], E[:nx, nx:]
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


class FeedbackNode:
    """Plan tracking at the node's rate: `set_plan(t0, plan)` then `step(t, x) -> u`."""

    def __init__(self, gain: np.ndarray, dt_plan: float, u_max: np.ndarray) -> None:
        self.gain = np.asarray(gain, dtype=float)
        if dt_plan <= 0:
            raise ValueError(f"dt_plan must be > 0 s, got {dt_plan}")
        self.dt_plan = float(dt_plan)
        self.u_max = np.asarray(u_max, dtype=float)
        if self.u_max.shape != (self.gain.shape[0],) or np.any(self.u_max <= 0):
            raise ValueError(f"u_max must have {self.gain.shape[0]} positive entries")
        self.t0: float | None = None
        self.plan: Plan | None = None

    def set_plan(self, t0: float, plan: Plan) -> None:
        """A new MPC plan whose x[0] is the state at time t0 [s]."""
        self.t0, self.plan = float(t0), plan

    def step(self, t: float, x: np.ndarray) -> np.ndarray:
        """The torque command (nu,) [N m] at time t [s] for the measured state x."""
        if self.plan is None:
            raise ValueError("FeedbackNode.step before the first set_plan")
        s = max(0.0, (t - self.t0) / self.dt_plan)
        N = self.plan.u.shape[0]
        k = min(int(s), N - 1)
        a = min(s - k, 1.0)
        x_ref = (1.0 - a) * self.plan.x[k] + a * self.plan.x[k + 1]
        u = self.plan.u[k] + self.gain @ (x_ref - np.asarray(x, dtype=float))
        return np.clip(u, -self.u_max, self.u_max)
