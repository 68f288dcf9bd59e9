"""All channels' predict + correct of the constant-acceleration filter as one generated function.

`channel_predict`, `channel_correct_position` and `channel_correct_position_velocity` are one
channel's Kalman steps written out on scalars (the matrix products of
`acceleration_filter`'s docstring with F's and H's zeros dropped; the covariance as its upper
triangle (p00, p01, p02, p11, p12, p22), so it stays exactly symmetric). The same code runs on
Python floats (the filter's `predict`) and on CasADi SX scalars: `update_function` builds from
it one Function for all n channels, and `BatchedUpdate` evaluates that Function compiled
(robot_stack.codegen, cached on disk; CasADi's virtual machine without a compiler) on
persistent buffers. The compiled code performs the same IEEE operations in the same order as
the Python floats (no contraction into fused multiply-adds: `-ffp-contract=off`), so both give
the same numbers bit for bit (tests/estimation/test_acceleration_update.py).

Function inputs (all dense columns): x (3n) the states, row-major (n, 3); P (9n) the
covariances, row-major (n, 3, 3), only the upper triangles read; step (2 + 6n) F's f01 = dt,
f02 = dt^2/2 and each channel's Q upper triangle (zeros: no predict, the identity exactly);
z (n, or 2n: positions then velocities); r (n or 2n: the variances in the same order).
Outputs: x_next (3n), P_next (9n, symmetric), estimate (4n: positions, velocities,
accelerations, acceleration variances).
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from robot_stack import codegen

# exact IEEE products and sums as written, no fused multiply-adds: equal to the Python floats
CODEGEN_OPTIONS = codegen.CodegenOptions(flags=("-O2", "-ffp-contract=off"))


def channel_predict(x: Sequence, P: Sequence, f01, f02, Q: Sequence) -> tuple[tuple, tuple]:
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


def channel_correct_position(x: Sequence, P: Sequence, p, r_p) -> tuple[tuple, tuple]:
    """The update with a measured position p (H = [1, 0, 0], variance r_p), Joseph form."""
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


def channel_correct_position_velocity(x: Sequence, P: Sequence, p, v, r_p, r_v) -> tuple[tuple, tuple]:
    """The update with a measured position p and velocity v (H = [[1, 0, 0], [0, 1, 0]], R =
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


def upper(P: Sequence) -> tuple:
    """The upper triangle (6,) of a row-major 3x3 (9,)."""
    return P[0], P[1], P[2], P[4], P[5], P[8]


def full(P: Sequence) -> tuple:
    """The row-major symmetric 3x3 (9,) of an upper triangle (6,)."""
    p00, p01, p02, p11, p12, p22 = P
    return p00, p01, p02, p01, p11, p12, p02, p12, p22


def update_function(n: int, with_velocity: bool) -> ca.Function:
    """predict + correct of n channels (see the module docstring), on SX: position only, or
    position and velocity."""
    m = 2 * n if with_velocity else n
    x, P = ca.SX.sym("x", 3 * n), ca.SX.sym("P", 9 * n)
    step, z, r = ca.SX.sym("step", 2 + 6 * n), ca.SX.sym("z", m), ca.SX.sym("r", m)
    f01, f02 = step[0], step[1]
    x_next, P_next, estimate = [], [], [[], [], [], []]
    for i in range(n):
        xi, Pi = channel_predict([x[3 * i + j] for j in range(3)], upper([P[9 * i + j] for j in range(9)]),
                                 f01, f02, [step[2 + 6 * i + j] for j in range(6)])
        if with_velocity:
            xi, Pi = channel_correct_position_velocity(xi, Pi, z[i], z[n + i], r[i], r[n + i])
        else:
            xi, Pi = channel_correct_position(xi, Pi, z[i], r[i])
        x_next += xi
        P_next += full(Pi)
        for column, value in zip(estimate, (*xi, Pi[5])):
            column.append(value)
    name = f"acceleration_update_{'pv' if with_velocity else 'p'}_{n}"
    return ca.Function(name, [x, P, step, z, r],
                       [ca.vertcat(*x_next), ca.vertcat(*P_next), ca.vertcat(*sum(estimate, []))],
                       ["x", "P", "step", "z", "r"], ["x_next", "P_next", "estimate"])


class BatchedUpdate:
    """The n channels' state (n, 3) and covariance (n, 3, 3), updated in place by the generated
    function: `update(step, position, velocity=None)` (step: the Function's `step` input or
    None for no predict) leaves the new estimate (4n,) in `estimate` (overwritten next call)."""

    def __init__(self, n: int, r_position: np.ndarray, r_velocity: np.ndarray | None,
                 options: codegen.CodegenOptions | None = None) -> None:
        self.n = n
        self.state = np.zeros((n, 3))
        self.covariance = np.zeros((n, 3, 3))
        self.estimate = np.zeros(4 * n)
        self._x, self._P = self.state.reshape(-1), self.covariance.reshape(-1)   # views
        self._x_next, self._P_next = np.zeros(3 * n), np.zeros(9 * n)
        self._step = np.zeros(2 + 6 * n)
        self._no_step = np.zeros(2 + 6 * n)
        self._loaded: np.ndarray | None = None      # the step array in self._step
        self._z = np.zeros(2 * n)
        self._r = np.concatenate([r_position, np.zeros(n) if r_velocity is None else r_velocity]).astype(float)
        variants = [False] if r_velocity is None else [False, True]
        functions = [update_function(n, v) for v in variants]
        options = options or CODEGEN_OPTIONS
        try:
            if options.codegen:
                compiled = codegen.compile_functions(functions, options).functions
                functions = [compiled[f.name()] for f in functions]
        except codegen.CompilerNotFoundError:
            pass   # CasADi's virtual machine: the same numbers, slower
        self._buffers = []          # (buffer, evaluate) per variant; the buffers must outlive every call
        for f, with_velocity in zip(functions, variants):
            m = 2 * n if with_velocity else n
            buffer, evaluate = f.buffer()
            for i, a in enumerate((self._x, self._P, self._step, self._z[:m], self._r[:m])):
                buffer.set_arg(i, memoryview(a))
            for i, a in enumerate((self._x_next, self._P_next, self.estimate)):
                buffer.set_res(i, memoryview(a))
            self._buffers.append((buffer, evaluate))

    def update(self, step: np.ndarray | None, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Predict with `step` (None: none) and correct with position (n,) [and velocity (n,)]."""
        step = self._no_step if step is None else step
        if step is not self._loaded:
            self._step[:] = step
            self._loaded = step
        n = self.n
        self._z[:n] = position
        if velocity is None:
            evaluate = self._buffers[0][1]
        else:
            self._z[n:] = velocity
            evaluate = self._buffers[1][1]
        evaluate()
        self._x[:] = self._x_next
        self._P[:] = self._P_next
