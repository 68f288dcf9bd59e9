import numpy as np
import pytest

from robot_stack.learning import KalmanAdapter, TaskData, fit_multitask, fit_nn, fit_offset, fit_singletask
from robot_stack.learning.component_data import component_data
from robot_stack.learning.predictive_objective import multitask_objective
from robot_stack.learning.hyperparameter_solver import HyperparameterSolver

from conftest import sine_tasks

SHARED = (1.3, 3.1)


def shared_frequency_tasks(n=150, seed=0):
    w1, w2 = SHARED
    return sine_tasks([[(w1, 1.0, 0.0), (w2, 0.0, 0.6)],
                       [(w1, -0.4, 0.8), (w2, 1.0, 0.0)],
                       [(w1, 0.0, -1.0), (w2, 0.5, 0.5)]], n=n, lo=0.0, hi=2.0, noise=0.05, seed=seed)


@pytest.fixture(scope="module")
def shared_model():
    return fit_multitask(shared_frequency_tasks(), n_frequencies=2, seed=0)


def test_multitask_recovers_shared_frequencies(shared_model):
    omega = np.sort(np.abs(shared_model.components[0].features.omega.ravel()))
    for w_true, w in zip(SHARED, omega):
        assert abs(w - w_true) / w_true < 0.02, omega
    # noise variances close to the true 0.05**2 for every task
    np.testing.assert_allclose(shared_model.components[0].noise_var, 0.05**2, rtol=0.5)


def test_multitask_is_deterministic():
    tasks = shared_frequency_tasks(n=80, seed=3)
    a = fit_multitask(tasks, 2, seed=5, n_restarts=2)
    b = fit_multitask(tasks, 2, seed=5, n_restarts=2)
    np.testing.assert_array_equal(a.components[0].features.omega, b.components[0].features.omega)


def test_greedy_start_beats_random_starts_of_the_same_budget():
    # Restart 0 starts from the greedy grid selection, restarts 1.. from frequencies drawn from the
    # spectral prior; each gets the same Ipopt budget. On this landscape (local minima about
    # 1 / (input range) apart) the random starts end in worse minima and the greedy one in the best.
    m = fit_multitask(shared_frequency_tasks(n=80, seed=1), 2, seed=0, n_restarts=5)
    info = m.info["components"][0]
    greedy, random_starts = info["restart_objectives"][0], info["restart_objectives"][1:]
    assert greedy < min(random_starts) - 0.5
    assert info["best_restart"] == 0 and info["objective"] == pytest.approx(greedy)


def test_trained_prior_adapts_to_a_new_task(shared_model):
    # a held-out task made of the shared frequencies is learned from few samples
    w1, w2 = SHARED
    rng = np.random.default_rng(7)
    z = rng.uniform(0, 2, size=30)
    truth = lambda z: 0.7 * np.sin(2 * np.pi * w1 * z) - 0.5 * np.cos(2 * np.pi * w2 * z)
    ad = KalmanAdapter(shared_model, sigma_q=0.0, sigma_r=0.05**2)
    ad.update(z[:, None], truth(z) + 0.05 * rng.normal(size=30))
    zt = np.linspace(0, 2, 200)
    mean, var = ad.predict(zt[:, None])
    assert np.sqrt(np.mean((mean - truth(zt)) ** 2)) < 0.1
    # and the offset model cannot do that
    off = fit_offset(shared_frequency_tasks())
    ao = KalmanAdapter(off, sigma_q=0.0, sigma_r=0.05**2)
    ao.update(z[:, None], truth(z))
    assert np.sqrt(np.mean((ao.predict(zt[:, None])[0] - truth(zt)) ** 2)) > 0.4


def test_ipopt_reaches_a_stationary_point():
    tasks = shared_frequency_tasks(n=80)
    m = fit_multitask(tasks, 2, seed=0, n_restarts=1)
    data = component_data(tasks, 0, seed=0)
    expr, x, layout = multitask_objective(m.components[0].features, data.z, data.y, data.splits)
    import casadi as ca
    g = ca.Function("g", [x], [ca.gradient(expr, x)])
    c = m.components[0]
    scale = data.y_scale**2
    x_opt = layout.pack(c.features.get_params(), np.log(c.prior_var / scale), np.log(c.noise_var / scale))
    grad = np.asarray(g(x_opt)).ravel()
    # the frequencies are interior: their gradient vanishes
    assert np.max(np.abs(grad[:2])) < 1e-2


def test_offset_model_learns_constant_error():
    rng = np.random.default_rng(0)
    tasks = [TaskData(rng.uniform(0, 1, (100, 1)), c + 0.1 * rng.normal(size=100), f"c{c}") for c in (-1.6, 0.5, 2.0)]
    m = fit_offset(tasks)
    assert m.components[0].n_features == 1
    ad = KalmanAdapter(m, sigma_q=0.0, sigma_r=0.01)
    ad.update(rng.uniform(0, 1, (40, 1)), -1.0 + 0.1 * rng.normal(size=40))
    assert ad.mean[0][0] == pytest.approx(-1.0, abs=0.05)
    # the prior lets a few samples move K well beyond the noise level
    assert m.components[0].prior_var[0] > 10 * m.components[0].noise_var.max()
    np.testing.assert_allclose(m.components[0].noise_var, 0.01, rtol=0.5)


def test_singletask_fits_its_task_by_marginal_likelihood():
    task = sine_tasks([[(1.7, 1.0, 0.5)]], n=200, hi=2.0, noise=0.05)[0]
    m = fit_singletask(task, 1, seed=0)
    assert abs(m.components[0].features.omega[0, 0] - 1.7) / 1.7 < 0.02
    assert m.components[0].noise_var[0] == pytest.approx(0.05**2, rel=0.5)
    assert m.method == "singletask" and m.task_names == [task.name]


def test_nn_training_lowers_the_objective_and_predicts():
    tasks = shared_frequency_tasks(n=100)
    m = fit_nn(tasks, hidden=(10, 10), n_features=6, n_iter=300, lr=0.02, seed=0)
    assert m.components[0].features.kind == "mlp"
    info = m.info["components"][0]
    data = component_data(tasks, 0, seed=0)
    from robot_stack.learning import MLPFeatures
    from robot_stack.learning.nn_training import _input_scaled_init
    fm0 = MLPFeatures(1, (10, 10), 6, seed=0)
    expr, x, layout = multitask_objective(fm0, data.z, data.y, data.splits)
    f = HyperparameterSolver(expr, x).value
    start = f(layout.pack(_input_scaled_init(fm0, data.z_all), np.zeros(6), np.full(3, np.log(0.1))))
    assert info["objective"] < start - 0.3


def test_multi_output_components_are_fitted_separately():
    rng = np.random.default_rng(2)
    tasks = []
    for m, (a, b) in enumerate([(1.0, -0.5), (-0.6, 1.2), (0.3, 0.8)]):
        z = rng.uniform(0, 2, size=(120, 1))
        y = np.column_stack([a * np.sin(2 * np.pi * 1.3 * z[:, 0]), b + 0 * z[:, 0]]) + 0.05 * rng.normal(size=(120, 2))
        tasks.append(TaskData(z, y, f"t{m}", output_names=["acc_x", "acc_z"]))
    model = fit_multitask(tasks, 1, seed=0, n_restarts=1)
    assert model.n_outputs == 2 and model.output_names == ["acc_x", "acc_z"]
    assert abs(model.components[0].features.omega[0, 0] - 1.3) < 0.03
    assert abs(model.components[1].features.omega[0, 0]) < 0.1  # a constant: zero frequency
    mean, var = model.predict(np.zeros((5, 1)))
    assert mean.shape == (5, 2) and var.shape == (5, 2)


@pytest.mark.slow
def test_nn_runs_at_the_papers_largest_ablation_size():
    from robot_stack.learning import paper_problems as pp
    tasks, _ = pp.sin_exp_tasks(pp.sin_exp_parameters(15, 0), (0.35, 0.65), 0)
    m = fit_nn(tasks, hidden=(100, 100), n_features=20, n_iter=50, seed=0)
    assert m.components[0].n_features == 20 and len(m.task_names) == 15
    assert np.isfinite(m.info["components"][0]["objective"])
