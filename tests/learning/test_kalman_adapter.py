import numpy as np
import pytest

from robot_stack.learning import ComponentModel, ErrorModel, KalmanAdapter, TrigFeatures
from robot_stack.learning.bayes_linear import posterior


def model(n_out=1, lam=(1.0, 2.0, 0.5, 1.5)):
    comps = [ComponentModel(TrigFeatures(np.array([[1.2], [3.4]])), prior_var=np.array(lam), noise_var=[0.04])
             for _ in range(n_out)]
    return ErrorModel(comps, input_names=["z"], output_names=[f"e{j}" for j in range(n_out)])


def test_zero_process_noise_equals_batch_posterior(rng):
    m = model()
    z = rng.uniform(0, 1, size=(60, 1))
    y = rng.normal(size=60)
    ad = KalmanAdapter(m, sigma_q=0.0, sigma_r=0.04)
    ad.update(z[:30], y[:30])
    for i in range(30, 60):
        ad.update(z[i], y[i])
    post = posterior(m.features(z), y, m.components[0].prior_var, 0.04)
    np.testing.assert_allclose(ad.mean[0], post.mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ad.cov[0], post.cov, rtol=1e-8, atol=1e-12)
    zt = rng.uniform(0, 1, size=(5, 1))
    mean, var = ad.predict(zt)
    ref_mean, ref_var = post.predict(m.features(zt))
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-9)
    np.testing.assert_allclose(var, ref_var, rtol=1e-8)


def test_random_walk_inflates_covariance_by_sigma_q():
    m = model()
    ad = KalmanAdapter(m, sigma_q=0.1, sigma_r=0.04)
    # a measurement at z = 0 sees only the cos features; sin variances grow by exactly sigma_q
    ad.update(np.zeros(1), 0.3)
    np.testing.assert_allclose(np.diag(ad.cov[0])[:2], np.array([1.0, 2.0]) + 0.1, rtol=1e-12)


def test_tracks_a_drifting_coefficient(rng):
    m = model()
    ad = KalmanAdapter(m, sigma_q=1e-3, sigma_r=0.01)
    k = np.array([0.5, 0.0, -0.3, 0.0])
    for t in range(2000):
        if t == 1000:
            k = np.array([-0.5, 0.2, 0.4, 0.0])
        z = rng.uniform(0, 1, size=1)
        ad.update(z, m.features(z)[0] @ k + 0.1 * rng.normal())
    np.testing.assert_allclose(ad.mean[0], k, atol=0.1)


def test_nan_measurement_is_rejected_and_state_unchanged():
    ad = KalmanAdapter(model(), sigma_q=1e-4, sigma_r=0.04)
    ad.update(np.array([0.3]), 1.0)
    mean, cov = ad.mean[0].copy(), ad.cov[0].copy()
    with pytest.raises(ValueError, match="NaN"):
        ad.update(np.array([[0.1], [0.2]]), np.array([0.5, np.nan]))
    with pytest.raises(ValueError, match="NaN"):
        ad.update(np.array([np.nan]), 0.5)
    np.testing.assert_array_equal(ad.mean[0], mean)
    np.testing.assert_array_equal(ad.cov[0], cov)
    skip = KalmanAdapter(model(), sigma_q=0.0, sigma_r=0.04, on_invalid="skip")
    assert skip.update(np.array([[0.1], [0.2]]), np.array([0.5, np.nan])) == 1
    assert skip.rejected == 1


def test_sigma_r_estimated_from_initial_batch(rng):
    m = model(lam=(1.0, 1.0, 1.0, 1.0))
    k = rng.normal(size=4)
    z = rng.uniform(0, 1, size=(400, 1))
    y = m.features(z) @ k + np.sqrt(0.09) * rng.normal(size=400)
    ad = KalmanAdapter(m, sigma_q=0.0, sigma_r=None, init_batch=400, sigma_r_bounds=(1e-3, 1e3))
    ad.update(z[:399], y[:399])
    assert not ad.ready
    ad.update(z[399:], y[399:])
    assert ad.ready
    assert ad.sigma_r[0] == pytest.approx(0.09, rel=0.2)
    # after the batch, the filter equals the batch posterior with the estimated noise
    post = posterior(m.features(z), y, np.ones(4), ad.sigma_r[0])
    np.testing.assert_allclose(ad.mean[0], post.mean, rtol=1e-8)


def test_multi_output_shapes_and_bad_shapes(rng):
    ad = KalmanAdapter(model(n_out=2), sigma_q=[0.0, 1e-4], sigma_r=[0.04, 0.04])
    ad.update(rng.uniform(size=(10, 1)), rng.normal(size=(10, 2)))
    mean, var = ad.predict(rng.uniform(size=(3, 1)))
    assert mean.shape == (3, 2) and var.shape == (3, 2)
    assert ad.stacked_mean().shape == (8,)
    with pytest.raises(ValueError, match="y must have shape"):
        ad.update(rng.uniform(size=(10, 1)), rng.normal(size=(10, 3)))
    with pytest.raises(ValueError, match="sigma_q"):
        KalmanAdapter(model(n_out=2), sigma_q=[0.1, 0.1, 0.1], sigma_r=0.1)


def test_innovation_gate_leaves_k_unchanged_on_an_outlier_and_matches_the_ungated_filter_otherwise(rng):
    m = model()
    k_true = np.array([0.5, 0.0, -0.3, 0.2])
    z = rng.uniform(0, 1, size=(300, 1))
    y = m.features(z) @ k_true + 0.1 * rng.normal(size=300)
    gated = KalmanAdapter(m, sigma_q=1e-6, sigma_r=0.01, innovation_gate=4.0)
    plain = KalmanAdapter(m, sigma_q=1e-6, sigma_r=0.01)
    for i in range(300):
        gated.update(z[i], float(y[i]))
        plain.update(z[i], float(y[i]))
    # inliers: the same filter (a sample beyond 4 predicted std of 0.1 noise is ~1e-4 likely)
    assert gated.gated == 0
    np.testing.assert_allclose(gated.mean[0], plain.mean[0], rtol=0, atol=0)
    # an outlier (a push: 50 std off) moves the plain filter's K, not the gated one's
    zo = np.array([0.3])
    phi = m.features(zo.reshape(1, -1))[0]
    s = float(np.sqrt(phi @ gated.cov[0] @ phi + 0.01))
    k_before, p_trace = gated.mean[0].copy(), np.trace(gated.cov[0])
    gated.update(zo, float(phi @ k_before + 50 * s))
    plain.update(zo, float(phi @ plain.mean[0] + 50 * s))
    assert gated.gated == 1
    np.testing.assert_array_equal(gated.mean[0], k_before)
    assert np.trace(gated.cov[0]) == pytest.approx(p_trace + 4 * 1e-6)   # only the random-walk step
    assert np.linalg.norm(plain.mean[0] - k_before) > 1e-3
    # just inside the gate: updated as usual
    gated.update(zo, float(phi @ gated.mean[0] + 3.9 * s))
    assert gated.gated == 1 and not np.array_equal(gated.mean[0], k_before)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_innovation_gate_must_be_positive(bad):
    with pytest.raises(ValueError, match="innovation_gate"):
        KalmanAdapter(model(), sigma_q=0.0, sigma_r=0.01, innovation_gate=bad)
