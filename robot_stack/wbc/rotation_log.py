"""The logarithm of a rotation matrix on CasADi SX (what pinocchio.log3 computes).

`log3(R)` -> the rotation vector theta * axis (3, 1), rad, theta in [0, pi], of a rotation
matrix R (3, 3). With s = |vee(R - R^T)| / 2 = sin(theta) and c = (tr R - 1) / 2 = cos(theta):

- theta = atan2(s, c) (well conditioned at every angle, unlike acos(c) near 0);
- away from pi: log = theta / s * vee(R - R^T) / 2, with theta / s = asin(s) / s by its
  series 1 + s^2 / 6 + 3 s^4 / 40 below s = 1e-4 (exact to rounding there);
- near pi (c < -0.9), where vee(R - R^T) vanishes: the axis from the symmetric part,
  a a^T = ((R + R^T) / 2 - c I) / (1 - c), its largest component first (sign: that of
  vee(R - R^T) there, + when it is 0), the others from the off-diagonal entries.

Both branches are evaluated (SX if_else); the one not taken is kept finite.
"""

from __future__ import annotations

import casadi as ca

SERIES_BELOW = 1e-4   # s = sin(theta) below which theta / s is its series (c > 0 side)
NEAR_PI_COS = -0.9    # cos(theta) below which the axis comes from the symmetric part


def log3(R: ca.SX) -> ca.SX:
    """Rotation vector (3, 1) of a rotation matrix R (3, 3) (module docstring)."""
    vee = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    s2 = ca.dot(vee, vee)
    s = ca.sqrt(s2)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = ca.atan2(s, c)
    ratio = ca.if_else(s < SERIES_BELOW, 1.0 + s2 / 6.0 + 3.0 * s2 * s2 / 40.0, theta / ca.fmax(s, SERIES_BELOW))
    nominal = ratio * vee

    one_minus_c = ca.fmax(1.0 - c, 1.0)          # in [1, 2] on the branch (c < -0.9)
    sq = [ca.fmax((R[i, i] - c) / one_minus_c, 0.0) for i in range(3)]   # a_i^2
    axes = []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        sign = ca.if_else(vee[k] < 0.0, -1.0, 1.0)
        a_k = sign * ca.sqrt(sq[k])
        den = 2.0 * one_minus_c * ca.fmax(ca.fabs(a_k), 0.5)   # |a_k| >= 1/sqrt(3) when it is the largest
        axis = [None, None, None]
        axis[k] = a_k
        axis[i] = sign * (R[i, k] + R[k, i]) / den
        axis[j] = sign * (R[j, k] + R[k, j]) / den
        axes.append(ca.vertcat(*axis))
    largest = ca.if_else(sq[0] >= ca.fmax(sq[1], sq[2]), axes[0], ca.if_else(sq[1] >= sq[2], axes[1], axes[2]))
    return ca.if_else(c < NEAR_PI_COS, theta * largest, nominal)
