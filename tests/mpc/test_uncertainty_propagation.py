"""Zero-order uncertainty propagation: the recursion against Monte Carlo, CasADi against numpy.

Monte Carlo: 2 x 10^4 draws of K ~ N(mean, P) (fixed seeds) rolled through the same
linearised model; its per-state variance must match the JOINT propagation within 5 % on
every stage of a 10-step horizon (the sample variance's relative standard error is
sqrt(2 / 2e4) = 1 %), and the INDEPENDENT approximation must miss it by more than that.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robot_stack.learning import ComponentModel, ErrorModel, TrigFeatures
from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.uncertainty_propagation import (
    INDEPENDENT,
    JOINT,
    HorizonPropagation,
    backoff,
    beta_from_chance,
    block_diag,
    error_sensitivity,
    error_variance,
    pack_covariance,
    propagate,
    propagate_casadi,
    std_expression,
    std_of,
)

N_SAMPLES = 20_000
N_STAGES = 10
TOL = 0.05


def _spd(rng, p, scale):
    L = rng.normal(size=(p, p))
    return scale * (L @ L.T / p + 0.2 * np.eye(p))


def _samples(rng, mean, P):
    return mean + rng.standard_normal((N_SAMPLES, mean.size)) @ np.linalg.cholesky(P).T


def _mc_linear(A, G, dK):
    """Per-stage sample variance (N+1, n_x) of dx_{k+1} = A_k dx_k + G_k dK, dx_0 = 0."""
    dx = np.zeros((dK.shape[0], A.shape[1]))
    var = [np.zeros(A.shape[1])]
    for Ak, Gk in zip(A, G, strict=True):
        dx = dx @ Ak.T + dK @ Gk.T
        var.append(dx.var(axis=0, ddof=1))
    return np.array(var)


def _rel_err(var, ref):
    return np.abs(var[1:] / ref[1:] - 1.0)


# -- a small linear system: two damped double integrators, a two-component trig error ------------
@pytest.fixture(scope="module")
def linear_case():
    rng = np.random.default_rng(3)
    dt = 0.1
    A1 = np.array([[1.0, dt], [0.0, 0.97]])
    A = np.kron(np.eye(2), A1)
    A[1, 2] = 0.05
    B_e_d = np.zeros((4, 2))
    B_e_d[0, 0] = B_e_d[2, 1] = 0.5 * dt * dt
    B_e_d[1, 0] = B_e_d[3, 1] = dt
    f1, f2 = TrigFeatures(np.array([[0.3], [0.8], [1.7]])), TrigFeatures(np.array([[0.5], [1.2]]))
    z = np.linspace(0.0, 1.0, N_STAGES)[:, None]          # a known schedule (z does not depend on x)
    phi = [f1.numpy(z), f2.numpy(z)]
    blocks = [_spd(rng, 6, 0.5), _spd(rng, 4, 0.8)]
    A_all = np.broadcast_to(A, (N_STAGES, 4, 4)).copy()
    G = error_sensitivity(B_e_d, phi)
    return {"A": A_all, "G": G, "B_e_d": B_e_d, "phi": phi, "blocks": blocks}


def test_linear_propagation_matches_monte_carlo(linear_case):
    c = linear_case
    P = block_diag(c["blocks"])
    rng = np.random.default_rng(8)
    K = _samples(rng, rng.normal(size=P.shape[0]), P)
    # the linear system itself (not only its linearisation): x_{k+1} = A x_k + b_k + G_k K
    x = np.zeros((N_SAMPLES, 4))
    b = np.array([0.0, 0.1, 0.0, -0.2])
    mc = [np.zeros(4)]
    for k in range(N_STAGES):
        x = x @ c["A"][k].T + b + K @ c["G"][k].T
        mc.append(x.var(axis=0, ddof=1))
    mc = np.array(mc)
    joint = propagate(c["A"], c["G"], c["blocks"]).variance()
    indep = propagate(c["A"], c["G"], c["blocks"], mode=INDEPENDENT).variance()
    print(f"\nlinear system, MC vs propagation: joint max rel err {_rel_err(joint, mc).max():.4f}, independent "
          f"rel err at the horizon's end per state {np.abs(indep[-1] / mc[-1] - 1).round(3)}")
    assert _rel_err(joint, mc).max() < TOL, _rel_err(joint, mc).max()
    # the per-stage-independent approximation misses every state's variance at the horizon's end
    assert np.all(np.abs(indep[-1] / mc[-1] - 1.0) > TOL), indep[-1] / mc[-1]


def test_independent_mode_is_b_e_d_var_b_e_d(linear_case):
    c = linear_case
    var = error_variance(c["phi"], c["blocks"])
    S = np.zeros((4, 4))
    for k in range(N_STAGES):
        S = c["A"][k] @ S @ c["A"][k].T + c["B_e_d"] @ np.diag(var[k]) @ c["B_e_d"].T
    np.testing.assert_allclose(propagate(c["A"], c["G"], c["blocks"], mode=INDEPENDENT).sigma[-1], S,
                               rtol=1e-12, atol=1e-15)


def test_joint_mode_is_the_sensitivity_form(linear_case):
    """x_k = M_k dK with M_{k+1} = A_k M_k + G_k: Sigma_k = M_k P M_k', Cov(x_k, K) = M_k P."""
    c = linear_case
    P = block_diag(c["blocks"])
    out = propagate(c["A"], c["G"], P)
    M = np.zeros((4, P.shape[0]))
    for k in range(N_STAGES):
        M = c["A"][k] @ M + c["G"][k]
        np.testing.assert_allclose(out.sigma[k + 1], M @ P @ M.T, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.cross[k + 1], M @ P, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("mode", [JOINT, INDEPENDENT])
def test_casadi_recursion_equals_numpy(linear_case, mode):
    c = linear_case
    P = block_diag(c["blocks"])
    S0 = 0.01 * np.eye(4)
    ref = propagate(c["A"], c["G"], P, sigma_x0=S0, mode=mode)
    sig, cross = propagate_casadi([ca.DM(a) for a in c["A"]], [ca.DM(g) for g in c["G"]], ca.DM(P),
                                  ca.DM(S0), mode=mode)
    for k in range(N_STAGES + 1):
        np.testing.assert_allclose(np.asarray(sig[k]), ref.sigma[k], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(cross[k]), ref.cross[k], rtol=1e-12, atol=1e-12)
    # and as symbols: one Function, P an input
    A_s = [ca.SX.sym(f"A{k}", 4, 4) for k in range(N_STAGES)]
    G_s = [ca.SX.sym(f"G{k}", 4, P.shape[0]) for k in range(N_STAGES)]
    P_s = ca.SX.sym("P", P.shape[0], P.shape[0])
    f = ca.Function("f", A_s + G_s + [P_s], [propagate_casadi(A_s, G_s, P_s, mode=mode)[0][-1]])
    out = f(*[ca.DM(a) for a in c["A"]], *[ca.DM(g) for g in c["G"]], ca.DM(P))
    ref0 = propagate(c["A"], c["G"], P, mode=mode).sigma[-1]
    np.testing.assert_allclose(np.asarray(out), ref0, rtol=1e-12, atol=1e-12)


# -- a small nonlinear system from an Ocp: a pendulum with a state-dependent trig error ------------
def _pendulum_ocp(N=N_STAGES, seed=4):
    rng = np.random.default_rng(seed)
    feat = TrigFeatures(np.array([[0.15, 0.05], [0.4, -0.1], [0.08, 0.3]]))
    lam = np.array([0.6, 0.4, 0.5, 0.3, 0.5, 0.4])
    model = ErrorModel([ComponentModel(feat, prior_var=lam, noise_var=[0.01], prior_mean=0.5 * rng.normal(size=6))],
                       ["th", "om"], ["e_om"])
    ocp = Ocp("pendulum_uncertainty", ["th", "om"], ["tau"])
    th, om = ocp.x[0], ocp.x[1]
    ocp.set_dynamics(ca.vertcat(om, -9.81 * ca.sin(th) - 0.3 * om + ocp.u[0]))
    ocp.add_error_model(model, target_states=["om"])          # z = (th, om): the error depends on x
    ocp.set_stage_cost(ca.vertcat(th, om, ocp.u[0]), [1.0, 0.1, 0.01])
    ocp.bound_inputs(["tau"], [-20.0], [20.0])
    ocp.N, ocp.T = N, 1.0
    return ocp, ca.vertcat(th, ca.sin(th) + 0.1 * om)


@pytest.fixture(scope="module")
def pendulum_case():
    ocp, c = _pendulum_ocp()
    hp = HorizonPropagation(ocp, constrained=c)
    rng = np.random.default_rng(5)
    par = np.tile(ocp.default_parameters()[:, None], (1, N_STAGES + 1))
    U = 2.0 * np.sin(0.6 * np.arange(N_STAGES))[:, None]
    X = [np.array([0.8, -0.5])]
    for k in range(N_STAGES):        # the nominal trajectory: the model at the mean of K
        X.append(np.asarray(hp.step(X[-1], U[k], par[:, k])).ravel())
    X = np.array(X)
    base = _spd(rng, 6, 1.0)
    A, G = hp.linearise(X, U, par)
    return {"ocp": ocp, "c": c, "hp": hp, "X": X, "U": U, "par": par, "base": base, "blocks": [0.03 * base],
            "A": A, "G": G}


def test_nonlinear_linearised_propagation_matches_monte_carlo(pendulum_case):
    c = pendulum_case
    dK = _samples(np.random.default_rng(6), np.zeros(6), c["blocks"][0])
    mc = _mc_linear(c["A"], c["G"], dK)
    joint = propagate(c["A"], c["G"], c["blocks"]).variance()
    indep = propagate(c["A"], c["G"], c["blocks"], mode=INDEPENDENT).variance()
    err_joint, err_indep = _rel_err(joint, mc), _rel_err(indep, mc)
    print(f"\npendulum, linearised MC vs propagation: joint max rel err {err_joint.max():.4f}, "
          f"independent max rel err per state {err_indep.max(axis=0).round(3)}")
    assert err_joint.max() < TOL
    assert np.all(err_indep.max(axis=0) > TOL)


@pytest.mark.parametrize("scale", [0.01, 0.03, 0.3])
def test_nonlinear_monte_carlo_vs_linear_propagation(pendulum_case, scale):
    """The draws of K through the nonlinear discrete model: the linearisation's own error, reported.

    P = scale * base: the largest std of e along the trajectory is 0.23, 0.40 and 1.27 rad/s^2.
    Zero-order propagation drops the product of dK and dx (the error depends on the state
    through z), so it holds while the spread is small and departs from the nonlinear spread
    as it grows (the last case, a stated limit).
    """
    c = pendulum_case
    P = scale * c["base"]
    K_mean = c["par"][:, 0]
    dK = _samples(np.random.default_rng(6), np.zeros(6), P)
    step = c["hp"].step.map(N_SAMPLES)
    x = np.tile(c["X"][0][:, None], (1, N_SAMPLES))
    mc = [np.zeros(2)]
    for k in range(N_STAGES):
        x = np.asarray(step(x, np.tile(c["U"][k], (1, N_SAMPLES)), (K_mean + dK).T))
        mc.append(x.var(axis=1, ddof=1))
    mc = np.array(mc)
    joint = propagate(c["A"], c["G"], [P]).variance()
    err = _rel_err(joint, mc)
    std_e = np.sqrt(error_variance([c["ocp"].error_terms[0].model.features(c["X"][:-1])], [P]).max())
    print(f"\npendulum, max std of e {std_e:.3f}: nonlinear MC vs linear propagation, max rel err per state "
          f"{err.max(axis=0).round(4)}, at the horizon's end {np.abs(joint[-1] / mc[-1] - 1).round(4)}")
    if scale < 0.1:
        assert err.max() < TOL
    else:
        assert err.max() > 2 * TOL


@pytest.mark.parametrize("mode", [JOINT, INDEPENDENT])
def test_horizon_function_equals_numpy(pendulum_case, mode):
    c = pendulum_case
    hp = c["hp"] if mode == JOINT else HorizonPropagation(c["ocp"], constrained=c["c"], mode=mode)
    S0 = np.diag([1e-4, 4e-4])
    ref = propagate(c["A"], c["G"], c["blocks"], sigma_x0=S0, mode=mode)
    sigma, cross, std = hp.evaluate(c["X"], c["U"], c["par"], c["blocks"], sigma_x0=S0)
    np.testing.assert_allclose(sigma, ref.sigma, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cross, ref.cross, rtol=1e-12, atol=1e-12)
    th = c["X"][:, 0]
    C = np.stack([np.array([[1.0, 0.0], [np.cos(t), 0.1]]) for t in th])   # c_x at the nominal states
    np.testing.assert_allclose(std, std_of(C, ref.sigma), rtol=1e-12, atol=1e-12)
    # a new P is a new input value, not a new function
    blocks2 = [_spd(np.random.default_rng(9), 6, 0.05)]
    sigma2, _, _ = hp.evaluate(c["X"], c["U"], c["par"], blocks2)
    np.testing.assert_allclose(sigma2, propagate(c["A"], c["G"], blocks2, mode=mode).sigma, rtol=1e-12, atol=1e-12)
    assert not np.allclose(sigma2, sigma)


def test_std_expression_equals_std_of(pendulum_case):
    c = pendulum_case
    ocp = c["ocp"]
    S = ca.SX.sym("S", 2, 2)
    f = ca.Function("std", [ocp.x, ocp.p, S], [std_expression(c["c"], ocp.x, S)])
    sigma = propagate(c["A"], c["G"], c["blocks"]).sigma
    k = N_STAGES
    C = np.array([[1.0, 0.0], [np.cos(c["X"][k, 0]), 0.1]])
    np.testing.assert_allclose(np.asarray(f(c["X"][k], c["par"][:, k], sigma[k])).ravel(),
                               std_of(C, sigma[k:k + 1])[0], rtol=1e-12)


def test_held_error_enters_through_rk4_b_e_d():
    """Linear OCP, z = the input: G_k = B_e,d phi(u_k)' with B_e,d = h (I + hA/2 + h^2A^2/6 + h^3A^3/24) B_e."""
    feat = TrigFeatures(np.array([[0.4], [1.3]]))
    model = ErrorModel([ComponentModel(feat, prior_var=np.ones(4), noise_var=[0.01])], ["f"], ["e"])
    ocp = Ocp("linear_uncertainty", ["p", "v"], ["f"])
    Ac = np.array([[0.0, 1.0], [-2.0, -0.5]])
    ocp.set_dynamics(ca.mtimes(ca.DM(Ac), ocp.x) + ca.vertcat(0, ocp.u[0]))
    ocp.add_error_model(model, target_states=["v"], z_names=["f"])
    ocp.set_stage_cost(ocp.x, [1.0, 1.0])
    ocp.N, ocp.T = 4, 0.4
    hp = HorizonPropagation(ocp)
    h = ocp.dt
    I2 = np.eye(2)
    Ad = I2 + h * Ac + h ** 2 * Ac @ Ac / 2 + h ** 3 * Ac @ Ac @ Ac / 6 + h ** 4 * Ac @ Ac @ Ac @ Ac / 24
    B_e_d = h * (I2 + h * Ac / 2 + h ** 2 * Ac @ Ac / 6 + h ** 3 * Ac @ Ac @ Ac / 24) @ np.array([[0.0], [1.0]])
    U = np.array([[0.1], [0.5], [-0.3], [0.9]])
    X = np.zeros((5, 2))
    par = np.tile(ocp.default_parameters()[:, None], (1, 5))
    A, G = hp.linearise(X, U, par)
    np.testing.assert_allclose(A, np.broadcast_to(Ad, (4, 2, 2)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(G, error_sensitivity(B_e_d, [feat.numpy(U)]), rtol=1e-12, atol=1e-15)


def test_at_the_rti_iterate(pendulum_case):
    """The propagation at an RTI solver's iterate and parameters, as a preparation would call it."""
    from robot_stack.codegen import CodegenOptions
    from robot_stack.mpc import RTISolver, SolverOptions

    c = pendulum_case
    solver = RTISolver(c["ocp"], SolverOptions(codegen=CodegenOptions(codegen=False)))
    x0 = np.array([0.8, -0.5])
    solver.set_initial_guess(x0)
    for _ in range(3):
        solver.step(x0)
    X, U, _ = solver.layout.split(solver.w)
    sigma, _, std = c["hp"].evaluate(X, U, solver.parameters, c["blocks"])
    A, G = c["hp"].linearise(X, U, solver.parameters)
    np.testing.assert_allclose(sigma, propagate(A, G, c["blocks"]).sigma, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(std)) and np.all(std[1:] > 0) and np.all(std[0] == 0)


# -- chance constraints and bad input ---------------------------------------------------------------
def test_beta_from_chance_and_backoff():
    from scipy.stats import norm

    for level in (0.5, 0.8, 0.95, 0.99, 0.999):
        assert beta_from_chance(level) == pytest.approx(norm.ppf(level), rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(backoff(beta_from_chance(0.95), np.array([0.0, 0.2])), [0.0, 0.2 * norm.ppf(0.95)])
    s = ca.SX.sym("s")
    assert float(ca.Function("b", [s], [backoff(2.0, s)])(0.25)) == 0.5
    for bad in (0.0, 1.0, -0.5, 2.0, float("nan")):
        with pytest.raises(ValueError, match="level"):
            beta_from_chance(bad)
    with pytest.raises(ValueError, match="std"):
        backoff(1.0, np.array([-0.1]))
    with pytest.raises(ValueError, match="beta"):
        backoff(float("inf"), 0.1)


def test_bad_input(linear_case):
    c = linear_case
    with pytest.raises(ValueError, match="mode"):
        propagate(c["A"], c["G"], c["blocks"], mode="independant")
    with pytest.raises(ValueError, match="G must have shape"):
        propagate(c["A"], c["G"][:, :, :5], c["blocks"])
    with pytest.raises(ValueError, match="symmetric"):
        propagate(c["A"], c["G"], np.triu(block_diag(c["blocks"])))
    with pytest.raises(ValueError, match="finite"):
        propagate(c["A"] * np.nan, c["G"], c["blocks"])
    with pytest.raises(ValueError, match="B_e_d"):
        error_sensitivity(np.zeros((4, 3)), c["phi"])
    ocp, cx = _pendulum_ocp(N=3)
    with pytest.raises(ValueError, match="input u"):
        HorizonPropagation(ocp, constrained=ocp.u[0] + cx[0])
    hp = HorizonPropagation(ocp)
    X, U, par = np.zeros((4, 2)), np.zeros((3, 1)), np.tile(ocp.default_parameters()[:, None], (1, 4))
    with pytest.raises(ValueError, match="cov_blocks"):
        hp.evaluate(X, U, par, [np.eye(5)])
    with pytest.raises(ValueError, match="finite"):
        hp.evaluate(X * np.nan, U, par, [np.eye(6)])
    assert pack_covariance([np.eye(6)]).shape == (36,)
    plain = Ocp("no_error", ["a"], ["b"])
    plain.set_dynamics(plain.u)
    plain.set_stage_cost(plain.x, [1.0])
    with pytest.raises(ValueError, match="no error model"):
        HorizonPropagation(plain)
