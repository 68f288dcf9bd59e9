"""Where each decision variable sits in the whole-body QP's vector x.

x = (a, f_1, ..., f_nfeet, f_ee):
    a      (nv,)  generalized accelerations (Pinocchio's v-derivative: base local twist
                  rate, then joint accelerations), m/s^2, rad/s^2
    f_i    (3,)   ground force on stance foot i, world axes, N
    f_ee   (3,)   object force on the robot at the tool point, world axes, N

Joint torques are not variables: tau = M_j a + h_j - J_c,j^T f - J_ee,j^T f_ee is an
affine function of x (the actuated rows of the dynamics), so limits on tau become
inequality rows and the QP stays at 40 variables instead of 59, which makes each tick's
solve cheaper (docs/platform-notes.md, "Whole-body QP").
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

#: proxsuite's "no bound" value for l / u.
QP_INFINITY = 1e20


@dataclass(frozen=True)
class QpLayout:
    """Index map of x for nv generalized velocities and n_feet point contacts (the slices are
    computed once: the QP's builders read them several times a tick)."""

    nv: int
    n_feet: int

    @cached_property
    def n_x(self) -> int:
        return self.nv + 3 * self.n_feet + 3

    @cached_property
    def n_forces(self) -> int:
        """Number of force variables x[nv:] (feet, then the end effector)."""
        return 3 * self.n_feet + 3

    @cached_property
    def a(self) -> slice:
        return slice(0, self.nv)

    @cached_property
    def forces(self) -> slice:
        """All foot forces (3 n_feet,), foot after foot."""
        return slice(self.nv, self.nv + 3 * self.n_feet)

    def foot(self, i: int) -> slice:
        if not 0 <= i < self.n_feet:
            raise ValueError(f"foot index {i} out of range 0..{self.n_feet - 1}")
        return slice(self.nv + 3 * i, self.nv + 3 * i + 3)

    @cached_property
    def ee_force(self) -> slice:
        start = self.nv + 3 * self.n_feet
        return slice(start, start + 3)
