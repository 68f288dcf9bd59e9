import casadi as ca
import numpy as np
import pytest

from robot_stack.learning import ConstantFeatures, MLPFeatures, TrigFeatures


def test_trig_features_closed_form(rng):
    omega = np.array([[1.5, -0.5], [3.0, 2.0]])
    z = rng.normal(size=(7, 2))
    phi = TrigFeatures(omega).numpy(z)
    ph = 2 * np.pi * z @ omega.T
    np.testing.assert_allclose(phi, np.hstack([np.sin(ph), np.cos(ph)]), rtol=1e-12, atol=1e-13)
    phib = TrigFeatures(omega, bias=True).numpy(z)
    np.testing.assert_allclose(phib[:, -1], 1.0)
    assert phib.shape == (7, 5)


@pytest.mark.parametrize("fm", [
    TrigFeatures(np.array([[1.0, 2.0], [0.3, -4.0], [2.5, 0.0]])),
    TrigFeatures(np.array([[1.0, 2.0]]), bias=True),
    ConstantFeatures(2),
    MLPFeatures(2, (7, 5), 4, seed=3),
])
def test_numpy_and_casadi_agree(fm, rng):
    z = rng.normal(size=(6, 2))
    zc = ca.SX.sym("z", 2, 1)
    f_col = ca.Function("phi", [zc], [fm.casadi_column(zc)])
    for i in range(6):
        np.testing.assert_allclose(np.asarray(f_col(z[i])).ravel(), fm.numpy(z)[i], rtol=1e-12, atol=1e-14)
    zm = ca.MX.sym("Z", 6, 2)
    f_mat = ca.Function("Phi", [zm], [fm.casadi(zm)])
    np.testing.assert_allclose(np.asarray(f_mat(z)), fm.numpy(z), rtol=1e-12, atol=1e-14)


def test_parameters_round_trip_and_symbolic_theta(rng):
    fm = MLPFeatures(3, (4, 6), 5, seed=1)
    theta = rng.normal(size=fm.n_params)
    fm2 = fm.with_params(theta)
    np.testing.assert_array_equal(fm2.get_params(), theta)
    z = rng.normal(size=(4, 3))
    th = ca.MX.sym("th", fm.n_params)
    f = ca.Function("f", [th], [fm.casadi(ca.DM(z), th)])
    np.testing.assert_allclose(np.asarray(f(theta)), fm2.numpy(z), rtol=1e-12)


def test_bad_feature_arguments():
    with pytest.raises(ValueError, match="omega"):
        TrigFeatures(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="shape"):
        TrigFeatures(np.ones((2, 3))).numpy(np.ones((4, 2)))
    with pytest.raises(ValueError, match="hidden"):
        MLPFeatures(2, (0, 3), 2)
