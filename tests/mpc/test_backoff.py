"""The cautious back-off of a soft row: beta * std of the propagated constrained state, per stage."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.stats import norm

from robot_stack.codegen import CodegenOptions
from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel, TrigFeatures
from robot_stack.mpc import RTISolver, SolverOptions
from robot_stack.mpc.backoff import StageBackoff, constant_covariance
from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.uncertainty_propagation import HorizonPropagation, error_variance, propagate

N = 10
LEVEL = 0.95
TH_MAX = 1.0


def _pendulum(features=None):
    feat = features or TrigFeatures(np.array([[0.15, 0.05], [0.4, -0.1], [0.08, 0.3]]))
    n = feat.n_features
    model = ErrorModel([ComponentModel(feat, prior_var=np.full(n, 0.5), noise_var=[0.01])], ["th", "om"], ["e_om"])
    ocp = Ocp("pendulum_backoff", ["th", "om"], ["tau"])
    th, om = ocp.x[0], ocp.x[1]
    ocp.set_dynamics(ca.vertcat(om, -9.81 * ca.sin(th) - 0.3 * om + ocp.u[0]))
    ocp.add_error_model(model, target_states=["om"])
    ocp.set_stage_cost(ca.vertcat(th - 0.9, om, ocp.u[0]), [1.0, 0.1, 0.01])
    b = ocp.parameter("th_backoff", 1, 0.0)
    ocp.add_constraint(th + b, -np.inf, TH_MAX, soft=True, l1=10.0, l2=100.0, name="th_stop")
    ocp.bound_inputs(["tau"], [-20.0], [20.0])
    ocp.N, ocp.T = N, 1.0
    return ocp, model


def _spd(seed, p, scale):
    L = np.random.default_rng(seed).normal(size=(p, p))
    return scale * (L @ L.T / p + 0.2 * np.eye(p))


@pytest.fixture(scope="module")
def case():
    ocp, model = _pendulum()
    solver = RTISolver(ocp, SolverOptions(codegen=CodegenOptions(codegen=False)))
    x0 = np.array([0.3, 0.8])
    solver.set_initial_guess(x0)
    for _ in range(3):
        solver.step(x0)
    return ocp, solver, x0


def _expected(ocp, solver, P):
    """beta * std of th per stage, recomputed: the numpy recursion on the OCP's linearisation at the
    solver's iterate, beta from scipy."""
    hp = HorizonPropagation(ocp)
    X, U, _ = solver.layout.split(solver.w)
    A, G = hp.linearise(X, U, solver.parameters)
    sigma = propagate(A, G, [P]).sigma
    return norm.ppf(LEVEL) * np.sqrt(sigma[:, 0, 0])


def test_backoff_parameter_is_beta_times_the_propagated_std(case):
    ocp, solver, _ = case
    P = _spd(1, 6, 0.05)
    sb = StageBackoff(ocp, ocp.x[0], "th_backoff", LEVEL, covariance=lambda: [P])
    b = sb.update(solver)
    expected = _expected(ocp, solver, P)
    np.testing.assert_allclose(solver.get_parameter("th_backoff")[:, 0], expected, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(b, expected, rtol=1e-9, atol=1e-14)
    assert b[0] == 0.0 and np.all(np.diff(b[1:]) != 0) and np.all(b[1:] > 0)
    # HorizonPropagation's own evaluate agrees (the same Function, unexpanded)
    X, U, _ = solver.layout.split(solver.w)
    std = HorizonPropagation(ocp, ocp.x[0]).evaluate(X, U, solver.parameters, [P])[2][:, 0]
    np.testing.assert_allclose(sb.std, std, rtol=1e-9, atol=1e-14)


def test_a_larger_P_lowers_the_bound_and_recompiles_nothing(case):
    ocp, solver, _ = case
    P = {"small": _spd(2, 6, 0.01)}
    sb = StageBackoff(ocp, ocp.x[0], "th_backoff", LEVEL, covariance=lambda: [P["now"]])
    fun = sb._std
    P["now"] = P["small"]
    b_small = sb.update(solver).copy()
    P["now"] = 4.0 * P["small"]
    b_large = sb.update(solver).copy()
    assert sb._std is fun
    bound_small, bound_large = TH_MAX - b_small, TH_MAX - b_large
    assert np.all(bound_large[1:] < bound_small[1:])
    np.testing.assert_allclose(b_large, 2.0 * b_small, rtol=1e-9)   # std scales with sqrt(P)
    np.testing.assert_allclose(b_large, _expected(ocp, solver, P["now"]), rtol=1e-9, atol=1e-14)


def test_the_plan_keeps_further_from_the_bound_with_the_backoff():
    """The QP sees the back-off: planned th at the last stages is lower with a larger P."""
    ends = []
    for scale in (0.0, 0.2):
        ocp, _ = _pendulum()
        solver = RTISolver(ocp, SolverOptions(codegen=CodegenOptions(codegen=False)))
        P = _spd(3, 6, 1.0) * scale
        sb = StageBackoff(ocp, ocp.x[0], "th_backoff", LEVEL, covariance=lambda: [P])
        x0 = np.array([0.9, 1.5])
        solver.set_initial_guess(x0)
        for _ in range(8):
            sb.update(solver)
            plan = solver.step(x0)
        ends.append(plan.x[-3:, 0].max())
    assert ends[1] < ends[0] - 1e-3


def test_error_variance_at_the_first_stage(case):
    ocp, solver, _ = case
    P = _spd(5, 6, 0.3)
    sb = StageBackoff(ocp, ocp.x[0], "th_backoff", LEVEL, covariance=lambda: [P])
    sb.compute(solver)
    X, _, _ = solver.layout.split(solver.w)
    feat = ocp.error_terms[0].model.components[0].features
    np.testing.assert_allclose(sb.error_var, error_variance([feat.numpy(X[:1])], [P])[0], rtol=1e-10)


def test_max_backoff_caps_it(case):
    ocp, solver, _ = case
    P = _spd(4, 6, 1.0)
    free = StageBackoff(ocp, ocp.x[0], "th_backoff", LEVEL, covariance=lambda: [P]).compute(solver)
    cap = 0.5 * free.max()
    capped = StageBackoff(ocp, ocp.x[0], "th_backoff", LEVEL, covariance=lambda: [P], max_backoff=cap).compute(solver)
    np.testing.assert_allclose(capped, np.minimum(free, cap), rtol=1e-12)
    assert np.any(free > cap)


def test_constant_covariance_is_a_constant_error_variance():
    ocp, model = _pendulum(ConstantFeatures(2))
    blocks = constant_covariance(ocp, 0.3)
    z = np.random.default_rng(0).normal(size=(7, 2))
    np.testing.assert_allclose(error_variance([model.components[0].features.numpy(z)], blocks), 0.3, rtol=1e-12)
    with pytest.raises(ValueError):
        constant_covariance(ocp, -1.0)


def test_bad_parameter_blocks():
    ocp, _ = _pendulum()
    with pytest.raises(KeyError):
        StageBackoff(ocp, ocp.x[0], "no_such_block", LEVEL)
    with pytest.raises(ValueError):
        StageBackoff(ocp, ocp.x[0], "K", LEVEL)       # size 6, not a back-off
    with pytest.raises(ValueError):
        StageBackoff(ocp, ocp.x[0], "th_backoff", 1.5)
