"""The real-time RTI scheme: prepare right after a feedback, solve that QP at the next
measurement (`feedback(x0, reuse_preparation=True)`) even if parameters were set since."""

from __future__ import annotations

import numpy as np

from robot_stack.mpc.problems import load_object as lo
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions


def _solver(cfg) -> RTISolver:
    return RTISolver(lo.load_object_ocp(cfg), SolverOptions.from_config(cfg.table("solver")))


def _warm(cfg, x0: np.ndarray) -> RTISolver:
    s = _solver(cfg)
    s.set_parameter("K", np.zeros(s.ocp.parameter_block("K").size))
    s.step(x0)
    s.step(x0 + 0.01)
    return s


def test_a_reused_preparation_solves_the_qp_of_the_old_parameters(load_cfg):
    x0 = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    k_new = np.full(_solver(load_cfg).ocp.parameter_block("K").size, 2.0)
    # a: prepared with K = 0, then K set, the prepared QP reused -> K = 0's plan
    a = _warm(load_cfg, x0)
    a.prepare()
    a.set_parameter("K", k_new)
    plan_a = a.feedback(x0, reuse_preparation=True)
    # b: the same iterate, K = 0 kept: the same plan
    b = _warm(load_cfg, x0)
    plan_b = b.feedback(x0)
    np.testing.assert_allclose(plan_a.x, plan_b.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan_a.u, plan_b.u, rtol=0, atol=1e-12)
    # c: K set, no reuse -> prepared again with the new K: another plan
    c = _warm(load_cfg, x0)
    c.prepare()
    c.set_parameter("K", k_new)
    plan_c = c.feedback(x0)
    assert np.abs(plan_c.u - plan_b.u).max() > 1e-3
    # the parameters set after the reused preparation act from the next preparation on
    d = _warm(load_cfg, x0)
    d.feedback(x0)                      # K = 0's QP, as a's reused one
    d.set_parameter("K", k_new)
    np.testing.assert_allclose(a.feedback(x0).u, d.feedback(x0).u, rtol=0, atol=1e-12)

def test_reuse_needs_a_preparation_at_the_current_iterate(load_cfg):
    """After a feedback the iterate has moved: reuse_preparation prepares anew (and reports it)."""
    x0 = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    a = _warm(load_cfg, x0)
    plan_a = a.feedback(x0, reuse_preparation=True)   # nothing prepared at this iterate
    b = _warm(load_cfg, x0)
    plan_b = b.feedback(x0)
    np.testing.assert_array_equal(plan_a.u, plan_b.u)
    assert plan_a.preparation_ms > 0.0
