import casadi as ca
import numpy as np

from robot_stack.learning import TrigFeatures
from robot_stack.learning.bayes_linear import log_predictive, posterior
from robot_stack.learning.component_data import component_data
from robot_stack.learning.predictive_objective import marginal_likelihood_objective, multitask_objective
from robot_stack.learning.bayes_linear import log_marginal_likelihood

from conftest import sine_tasks


def reference_objective(omega, lam, s2, data):
    """Eq. (3) by brute force with the numpy posterior."""
    fm = TrigFeatures(omega)
    total = 0.0
    for m, (z, y) in enumerate(zip(data.z, data.y)):
        phi = fm.numpy(z)
        for sp in data.splits[m]:
            post = posterior(phi[sp.train], y[sp.train], lam, s2[m])
            mean, var = post.predict(phi[sp.val], include_noise=True)
            total += sp.weight * -np.mean(log_predictive(y[sp.val], mean, var))
    return total / len(data.z)


def setup():
    tasks = sine_tasks([[(1.0, 1.0, 0.0)], [(2.5, 0.5, 0.8)], [(1.0, -0.7, 0.2), (2.5, 0.4, 0.0)]], n=80)
    data = component_data(tasks, 0, seed=0)
    fm = TrigFeatures(np.zeros((2, 1)))
    expr, x, layout = multitask_objective(fm, data.z, data.y, data.splits)
    return data, expr, x, layout


def test_objective_equals_brute_force():
    data, expr, x, layout = setup()
    f = ca.Function("J", [x], [expr])
    omega = np.array([[1.1], [2.4]])
    log_lam = np.log([0.5, 1.5, 0.8, 2.0])
    log_s2 = np.log([0.05, 0.1, 0.02])
    val = float(f(layout.pack(omega.ravel(), log_lam, log_s2)))
    ref = reference_objective(omega, np.exp(log_lam), np.exp(log_s2), data)
    assert abs(val - ref) < 1e-10 * max(1.0, abs(ref))


def test_gradient_matches_finite_differences():
    data, expr, x, layout = setup()
    fg = ca.Function("Jg", [x], [expr, ca.gradient(expr, x)])
    x0 = layout.pack([1.1, 2.4], np.log([0.5, 1.5, 0.8, 2.0]), np.log([0.05, 0.1, 0.02]))
    _, g = fg(x0)
    g = np.asarray(g).ravel()
    h = 1e-6
    fd = np.array([(float(fg(x0 + h * e)[0]) - float(fg(x0 - h * e)[0])) / (2 * h) for e in np.eye(x0.size)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_marginal_likelihood_objective_equals_numpy():
    tasks = sine_tasks([[(1.5, 1.0, 0.3)]], n=60)
    z, y = tasks[0].z, tasks[0].y[:, 0]
    fm = TrigFeatures(np.zeros((2, 1)))
    expr, x, layout = marginal_likelihood_objective(fm, z, y)
    f = ca.Function("J", [x], [expr])
    omega, lam, s2 = np.array([1.4, 0.6]), np.array([0.7, 1.2, 0.3, 0.9]), 0.05
    val = float(f(layout.pack(omega, np.log(lam), [np.log(s2)])))
    ref = -log_marginal_likelihood(TrigFeatures(omega[:, None]).numpy(z), y, lam, s2) / z.shape[0]
    assert abs(val - ref) < 1e-10
