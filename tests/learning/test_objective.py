import casadi as ca
import numpy as np
import pytest

from robot_stack.learning import TaskData, TrigFeatures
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


def eq3_function_space(omega, lam, s2, tasks, n_blocks=10):
    """Paper Eq. 3 in function space, independent of the library's posterior: per task the
    Gaussian process with kernel phi(z) diag(lam) phi(z')^T + s2 delta, conditioned on the
    training half (alternating time blocks), scored by scipy's normal log density on the
    validation half; -(1/M) sum_m (1/N_v) sum log q."""
    from scipy.stats import norm

    total = 0.0
    for m, t in enumerate(tasks):
        order = np.argsort(t.t if t.t is not None else np.arange(t.n_samples), kind="stable")
        blocks = np.array_split(order, n_blocks)
        tr, va = np.sort(np.concatenate(blocks[0::2])), np.sort(np.concatenate(blocks[1::2]))
        z, y = t.z[:, 0], t.y[:, 0]

        def phi(zz):
            a = 2 * np.pi * np.outer(zz, omega)
            return np.hstack([np.sin(a), np.cos(a)])

        k_tt = phi(z[tr]) @ np.diag(lam) @ phi(z[tr]).T + s2[m] * np.eye(tr.size)
        k_vt = phi(z[va]) @ np.diag(lam) @ phi(z[tr]).T
        k_vv = np.einsum("ij,j,ij->i", phi(z[va]), lam, phi(z[va])) + s2[m]
        mean = k_vt @ np.linalg.solve(k_tt, y[tr])
        var = k_vv - np.einsum("ij,ji->i", k_vt, np.linalg.solve(k_tt, k_vt.T))
        total += -np.mean(norm.logpdf(y[va], loc=mean, scale=np.sqrt(var)))
    return total / len(tasks)


def test_default_objective_is_eq3_as_published():
    """With the default split options every task has one split (weight 1), and the objective
    equals Eq. 3 computed in function space (a GP conditioned on each training half)."""
    tasks = sine_tasks([[(1.0, 1.0, 0.0)], [(2.5, 0.5, 0.8)], [(1.0, -0.7, 0.2), (2.5, 0.4, 0.0)]], n=80)
    data = component_data(tasks, 0, seed=0)
    assert [len(s) for s in data.splits] == [1, 1, 1] and all(s[0].weight == 1.0 for s in data.splits)
    fm = TrigFeatures(np.zeros((2, 1)))
    expr, x, layout = multitask_objective(fm, data.z, data.y, data.splits)
    f = ca.Function("J", [x], [expr])
    omega, lam, s2 = np.array([1.1, 2.4]), np.array([0.5, 1.5, 0.8, 2.0]), np.array([0.05, 0.1, 0.02])
    val = float(f(layout.pack(omega, np.log(lam), np.log(s2))))
    # the library scales y to unit RMS: the same objective up to log(scale) per sample
    scaled = [TaskData(t.z, t.y / data.y_scale, t.name, t=t.t) for t in tasks]
    ref = eq3_function_space(omega, lam, s2, scaled)
    assert abs(val - ref) < 1e-9 * max(1.0, abs(ref))
    # the few-shot extension is another objective
    few = component_data(tasks, 0, seed=0, few_shot_weight=0.5)
    expr2, x2, _ = multitask_objective(fm, few.z, few.y, few.splits)
    assert abs(float(ca.Function("J2", [x2], [expr2])(layout.pack(omega, np.log(lam), np.log(s2)))) - ref) > 1e-3


def test_context_size_draws_eq3s_training_set_from_the_training_blocks():
    """context_size k: one split per task whose D_t is k samples of the training blocks (seeded),
    D_v the validation blocks; the objective is then Eq. 3 with that D_t (function space)."""
    from robot_stack.learning.splits import block_split

    tasks = sine_tasks([[(1.0, 1.0, 0.0)], [(2.5, 0.5, 0.8)]], n=80)
    data = component_data(tasks, 0, seed=3, context_size=7)
    for t, splits in zip(tasks, data.splits):
        train, val = block_split(t, 10)
        assert len(splits) == 1 and splits[0].weight == 1.0
        assert splits[0].train.size == 7 and set(splits[0].train) < set(train)
        np.testing.assert_array_equal(splits[0].val, val)
    again = component_data(tasks, 0, seed=3, context_size=7)
    assert all(np.array_equal(a[0].train, b[0].train) for a, b in zip(data.splits, again.splits))
    other = component_data(tasks, 0, seed=4, context_size=7)
    assert any(not np.array_equal(a[0].train, b[0].train) for a, b in zip(data.splits, other.splits))
    with pytest.raises(ValueError, match="context_size"):
        component_data(tasks, 0, seed=3, context_size=0)
