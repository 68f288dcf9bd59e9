"""One tick of `FloatingBaseEstimator`'s Kalman filter with every foot in stance, as one generated function.

`stance_update_function` builds a CasADi MX Function of the leg kinematics (the SX Function of
`leg_kinematics.py`, called inside), the predict and the stance correction of
`base_estimator.py`, written as the same matrix operations:

    a = R_wi f_imu + g - omega_w x (omega_w x R r_imu)        (the lever term only if r_imu != 0)
    p += dt v + dt^2/2 a,  v += dt a
    P[0:3, :] += dt P[3:6, :],  P[:, 0:3] += dt P[:, 3:6],  P += Q (its diagonal and the p-v terms)
    y = (R r_i; -R dr_i; h),  S = H P H' + R_meas,  K' = S^-1 H P  (CasADi's LDL solve)
    x += K (y - H x),  P = (I - K H) P (I - K H)' + K R_meas K',  P = (P + P') / 2

H (entries 0, +-1) is a constant sparse matrix, so H x, P H' and H P H' are the same picks and
two-term sums as numpy's; the dense products are CasADi's loops instead of BLAS's kernels and
the solve CasADi's sparse LDL factorisation (S is symmetric) instead of LAPACK's LU: the
estimate equals the numpy form to rounding (tests/estimation/test_base_update.py: 1e-12 of
each component's scale; on the recorded readings about 1e-13).

`StanceUpdate` evaluates the Function compiled (robot_stack.codegen, cached on disk; CasADi's
virtual machine without a compiler) on persistent buffers: `state` (n,) and `covariance`
(n, n) are its own arrays, updated in place.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot_stack import codegen

CODEGEN_OPTIONS = codegen.CodegenOptions(flags=("-O2", "-ffp-contract=off"))
INPUTS = ("x", "P", "dt", "q_diag", "q_cross", "R", "R_wi", "accel_body", "omega_base", "joint_q", "joint_v")


def _cross(a: ca.MX, b: ca.MX) -> ca.MX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def stance_update_function(kinematics: ca.Function, n_feet: int, gravity: np.ndarray, r_imu_base: np.ndarray,
                           rvar: np.ndarray, use_foot_height: bool, foot_contact_height: float) -> ca.Function:
    """predict + correct with all n_feet in stance (see the module docstring). `kinematics`:
    (joint_q, joint_v, omega_base) -> (r (3 n_feet), dr (3 n_feet)), base frame."""
    n = 6 + 3 * n_feet
    k = n_feet
    m = 6 * k + (k if use_foot_height else 0)
    n_j = kinematics.size1_in(0)
    x_in, P_in = ca.MX.sym("x", n), ca.MX.sym("P", n, n)   # P symmetric: its buffer reads the same either way
    dt, q_diag, q_cross = ca.MX.sym("dt"), ca.MX.sym("q_diag", n), ca.MX.sym("q_cross")
    Rt, Rt_wi = ca.MX.sym("R", 3, 3), ca.MX.sym("R_wi", 3, 3)     # row-major buffers read column-major: R'
    R, R_wi = Rt.T, Rt_wi.T
    accel, omega = ca.MX.sym("accel_body", 3), ca.MX.sym("omega_base", 3)
    jq, jv = ca.MX.sym("joint_q", n_j), ca.MX.sym("joint_v", n_j)
    r, dr = kinematics(jq, jv, omega)
    # predict
    a = ca.mtimes(R_wi, accel) + ca.DM(gravity)
    if np.any(r_imu_base):
        omega_w = ca.mtimes(R, omega)
        a = a - _cross(omega_w, _cross(omega_w, ca.mtimes(R, ca.DM(r_imu_base))))
    p, v = x_in[0:3], x_in[3:6]
    x = ca.vertcat(p + (dt * v + (0.5 * dt * dt) * a), v + dt * a, x_in[6:])
    P = ca.vertcat(P_in[0:3, :] + dt * P_in[3:6, :], P_in[3:, :])
    P = ca.horzcat(P[:, 0:3] + dt * P[:, 3:6], P[:, 3:])
    cross = ca.DM(ca.Sparsity.triplet(n, n, [0, 1, 2, 3, 4, 5], [3, 4, 5, 0, 1, 2]), 1.0)
    P = P + ca.diag(q_diag) + q_cross * cross
    # correct: H as a constant sparse matrix (rows: foot positions, base velocity, foot heights)
    rows, cols, vals = [], [], []
    for i in range(k):
        fi = 6 + 3 * i
        for j in range(3):
            rows += [3 * i + j, 3 * i + j, 3 * k + 3 * i + j]
            cols += [j, fi + j, 3 + j]
            vals += [-1.0, 1.0, 1.0]
        if use_foot_height:
            rows.append(6 * k + i)
            cols.append(fi + 2)
            vals.append(1.0)
    H = ca.DM.triplet(rows, cols, ca.DM(vals), m, n)
    r_t, dr_t = ca.reshape(r, 3, k), ca.reshape(dr, 3, k)        # columns r_i, dr_i
    y = [ca.vec(ca.mtimes(R, r_t)), -ca.vec(ca.mtimes(R, dr_t))]
    if use_foot_height:
        y.append(ca.DM.ones(k) * foot_contact_height)
    y = ca.vertcat(*y)
    PHt = ca.mtimes(P, H.T)
    S = ca.mtimes(H, PHt) + ca.diag(ca.DM(rvar))
    K = ca.solve(S, PHt.T, "ldl").T
    x = x + ca.mtimes(K, y - ca.mtimes(H, x))
    A = ca.DM.eye(n) - ca.mtimes(K, H)
    P = ca.mtimes(ca.mtimes(A, P), A.T) + ca.mtimes(K * ca.repmat(ca.DM(rvar).T, n, 1), K.T)
    P = 0.5 * (P + P.T)
    return ca.Function(f"base_stance_update_{n_feet}",
                       [x_in, P_in, dt, q_diag, q_cross, Rt, Rt_wi, accel, omega, jq, jv],
                       [x, P], list(INPUTS), ["x_next", "P_next"])


class StanceUpdate:
    """The compiled all-stance tick on bound buffers: `state` (n,), `covariance` (n, n) (its own,
    updated in place by `update`)."""

    def __init__(self, function: ca.Function, options: codegen.CodegenOptions | None = None) -> None:
        options = options or CODEGEN_OPTIONS
        try:
            function = codegen.load_function(function, options)
        except codegen.CompilerNotFoundError:
            pass   # CasADi's virtual machine: the same numbers, slower
        self.function = function
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        n = self._args[0].size
        self.state = self._args[0]
        self.covariance = self._args[1].reshape(n, n)
        self._dt, self._q_diag, self._q_cross = self._args[2], self._args[3], self._args[4]
        self._R, self._R_wi, self._accel, self._omega, self._jq, self._jv = self._args[5:11]
        self._x_next, self._P_next = self._res
        self._loaded: tuple | None = None
        self._buffer, self._evaluate = function.buffer()   # kept: the buffer must outlive every call
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self._res):
            self._buffer.set_res(i, memoryview(a))

    def update(self, dt: float, noise: tuple[np.ndarray, float] | None, R: np.ndarray, R_wi: np.ndarray,
               accel_body: np.ndarray, omega_base: np.ndarray, joint_q: np.ndarray, joint_v: np.ndarray) -> None:
        """One tick: predict over dt [s] with noise (Q's diagonal, its p-v term; None: no predict,
        dt ignored), correct with the stance feet's kinematics."""
        if noise is not self._loaded:
            if noise is None:
                self._dt[0], self._q_diag[:], self._q_cross[0] = 0.0, 0.0, 0.0
            else:
                self._dt[0], self._q_diag[:], self._q_cross[0] = dt, noise[0], noise[1]
            self._loaded = noise
        self._R[:] = R.reshape(-1)
        self._R_wi[:] = R_wi.reshape(-1)
        self._accel[:] = accel_body
        self._omega[:] = omega_base
        self._jq[:] = joint_q
        self._jv[:] = joint_v
        self._evaluate()
        self.state[:] = self._x_next
        self._args[1][:] = self._P_next
