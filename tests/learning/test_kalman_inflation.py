"""KalmanAdapter's adaptive process noise (covariance inflation on inconsistent innovations).

The default adapter (inflation off) is compared bit for bit with K and P recorded from
the adapter before the option existed (tests/learning/data/kalman_default_reference.npz,
written by `python tests/learning/test_kalman_inflation.py --record`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from robot_stack.learning import ComponentModel, ErrorModel, KalmanAdapter, TrigFeatures
from robot_stack.learning.kalman_adapter import inflation_threshold

REFERENCE = Path(__file__).parent / "data" / "kalman_default_reference.npz"


# -- the recorded sequences -------------------------------------------------------------
def _one_component_model() -> ErrorModel:
    comp = ComponentModel(TrigFeatures(np.array([[0.7], [1.9], [3.1]])), prior_var=[1.0, 0.5, 0.8, 1.2, 0.3, 0.6],
                          noise_var=[0.02])
    return ErrorModel([comp], input_names=["z"], output_names=["e"])


def _two_component_model() -> ErrorModel:
    comps = [ComponentModel(TrigFeatures(np.array([[0.5, -0.3], [1.1, 0.8]])), prior_var=[0.9, 1.1, 0.7, 1.3],
                            noise_var=[0.03, 0.05], prior_mean=[0.1, -0.2, 0.0, 0.3]),
             ComponentModel(TrigFeatures(np.array([[0.2, 0.9], [1.4, -0.6], [0.6, 0.4]])),
                            prior_var=[0.5, 0.6, 0.7, 0.8, 0.9, 1.0], noise_var=[0.01])]
    return ErrorModel(comps, input_names=["z0", "z1"], output_names=["e0", "e1"])


def default_runs() -> dict[str, np.ndarray]:
    """K and P of default adapters along fixed random sequences (with a task switch halfway)."""
    out: dict[str, np.ndarray] = {}
    rng = np.random.default_rng(20240)
    # one component, sample by sample through the control loop's fast path
    m = _one_component_model()
    ad = KalmanAdapter(m, sigma_q=1e-3, sigma_r=0.01)
    k_true = rng.normal(size=6)
    means, covs = [], []
    for t in range(400):
        if t == 200:
            k_true = rng.normal(size=6)
        z = rng.uniform(-1.0, 1.0, size=1)
        y = float(m.features(z)[0] @ k_true + 0.1 * rng.normal())
        ad.update(z, y)
        means.append(ad.mean[0].copy())
        covs.append(ad.cov[0].copy())
    out["one_mean"], out["one_cov"] = np.array(means), np.array(covs)
    # two components, sigma_r estimated from a batch, then batches and single samples, with a gate
    m2 = _two_component_model()
    ad2 = KalmanAdapter(m2, sigma_q=[2e-4, 5e-4], sigma_r=None, init_batch=30, innovation_gate=3.5)
    ks = [rng.normal(size=4), rng.normal(size=6)]
    snap_mean, snap_cov = [[], []], [[], []]
    for t in range(60):
        if t == 30:
            ks = [rng.normal(size=4), rng.normal(size=6)]
        z = rng.uniform(-1.0, 1.0, size=(5, 2))
        y = np.column_stack([m2.features(z, j) @ ks[j] for j in range(2)]) + 0.1 * rng.normal(size=(5, 2))
        ad2.update(z, y)
        for j in range(2):
            snap_mean[j].append(ad2.mean[j].copy())
            snap_cov[j].append(ad2.cov[j].copy())
    for j in range(2):
        out[f"two_mean{j}"], out[f"two_cov{j}"] = np.array(snap_mean[j]), np.array(snap_cov[j])
    out["two_sigma_r"] = np.array(ad2.sigma_r, dtype=float)
    out["two_gated"] = np.array(ad2.gated)
    return out


def test_default_adapter_equals_recorded_values_bit_for_bit():
    ref = np.load(REFERENCE)
    now = default_runs()
    assert sorted(ref.files) == sorted(now)
    for name in ref.files:
        np.testing.assert_array_equal(now[name], ref[name], err_msg=name)


def test_inflation_off_explicitly_is_the_default_bit_for_bit():
    rng = np.random.default_rng(5)
    m = _one_component_model()
    a, b = KalmanAdapter(m, sigma_q=1e-3, sigma_r=0.01), KalmanAdapter(m, sigma_q=1e-3, sigma_r=0.01,
                                                                        inflation_level=None)
    k = rng.normal(size=6)
    for _ in range(100):
        z = rng.uniform(-1, 1, size=1)
        y = float(m.features(z)[0] @ k + 5.0 * rng.normal())   # wildly inconsistent innovations
        a.update(z, y)
        b.update(z, y)
    np.testing.assert_array_equal(a.mean[0], b.mean[0])
    np.testing.assert_array_equal(a.cov[0], b.cov[0])
    assert b.inflated == 0


def test_threshold_is_the_chi_square_quantile():
    from scipy.stats import chi2
    for level in (0.5, 0.9, 0.99, 0.9999):
        assert inflation_threshold(level) == pytest.approx(chi2.ppf(level, df=1), rel=1e-12)
    assert inflation_threshold(None) is None
    for bad in (0.0, 1.0, 1.5, -0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="inflation_level"):
            KalmanAdapter(_one_component_model(), sigma_q=0.0, sigma_r=0.01, inflation_level=bad)


def test_one_inflating_update_by_hand():
    m = _one_component_model()
    sigma_q, sigma_r, level = 1e-3, 0.01, 0.99
    ad = KalmanAdapter(m, sigma_q=sigma_q, sigma_r=sigma_r, inflation_level=level)
    z, y = np.array([0.37]), 4.0
    phi = m.features(z)[0]
    P = np.diag(m.components[0].prior_var) + sigma_q * np.eye(6)
    nu = y - phi @ m.components[0].prior_mean
    S = phi @ P @ phi + sigma_r
    gamma = inflation_threshold(level)
    assert nu * nu > gamma * S                     # the sample does inflate
    q = (nu * nu / gamma - S) / (phi @ phi)
    P = P + q * np.eye(6)
    S2 = phi @ P @ phi + sigma_r
    assert nu * nu / S2 == pytest.approx(gamma, rel=1e-12)   # consistent at the level after it
    gain = P @ phi / S2
    ad.update(z, y)
    np.testing.assert_allclose(ad.mean[0], m.components[0].prior_mean + gain * nu, rtol=1e-12)
    np.testing.assert_allclose(ad.cov[0], P - np.outer(gain, P @ phi), rtol=1e-12, atol=1e-15)
    assert ad.inflated == 1 and ad.max_inflation == pytest.approx(q, rel=1e-12)


def _consistent_sequence(rng, m, n, sigma_q, sigma_r):
    """Samples from the filter's own model: K from the prior, a random walk of variance sigma_q, noise sigma_r."""
    k = rng.normal(size=6) * np.sqrt(m.components[0].prior_var)
    for _ in range(n):
        k = k + np.sqrt(sigma_q) * rng.normal(size=6)
        z = rng.uniform(-1, 1, size=1)
        yield z, float(m.features(z)[0] @ k + np.sqrt(sigma_r) * rng.normal())


@pytest.mark.parametrize("sigma_q", [0.0, 1e-4])
def test_consistent_innovations_leave_p_unchanged(sigma_q):
    rng = np.random.default_rng(11)
    m = _one_component_model()
    plain = KalmanAdapter(m, sigma_q=sigma_q, sigma_r=0.01)
    infl = KalmanAdapter(m, sigma_q=sigma_q, sigma_r=0.01, inflation_level=0.9999)
    for z, y in _consistent_sequence(rng, m, 600, sigma_q, 0.01):
        plain.update(z, y)
        infl.update(z, y)
    assert infl.inflated == 0
    np.testing.assert_array_equal(infl.cov[0], plain.cov[0])
    np.testing.assert_array_equal(infl.mean[0], plain.mean[0])


def test_task_switch_widens_p_and_k_follows_faster():
    rng = np.random.default_rng(7)
    m = _one_component_model()
    lam = m.components[0].prior_var
    k_a, k_b = rng.normal(size=6) * np.sqrt(lam), rng.normal(size=6) * np.sqrt(lam)
    plain = KalmanAdapter(m, sigma_q=1e-5, sigma_r=0.01)
    infl = KalmanAdapter(m, sigma_q=1e-5, sigma_r=0.01, inflation_level=0.9999)
    trace_plain, trace_infl, err_plain, err_infl = [], [], [], []
    for t in range(800):
        k = k_a if t < 400 else k_b
        z = rng.uniform(-1, 1, size=1)
        y = float(m.features(z)[0] @ k + 0.1 * rng.normal())
        plain.update(z, y)
        infl.update(z, y)
        if t == 399:   # settled on task a, no inflation so far: the two filters are identical
            assert infl.inflated == 0
            np.testing.assert_array_equal(infl.cov[0], plain.cov[0])
            trace_settled = np.trace(plain.cov[0])
        trace_plain.append(np.trace(plain.cov[0]))
        trace_infl.append(np.trace(infl.cov[0]))
        err_plain.append(np.linalg.norm(plain.mean[0] - k))
        err_infl.append(np.linalg.norm(infl.mean[0] - k))
    switched = slice(400, 420)
    assert infl.inflated >= 1
    # after the switch P widens (by more than 10x at its peak), the plain filter's does not
    assert max(trace_infl[switched]) > 10 * trace_settled
    assert max(trace_plain[switched]) < 1.1 * trace_settled
    # and K reaches the new task sooner: 20 samples after the switch, the error is less than half
    assert err_infl[420] < 0.5 * err_plain[420]
    # once the new task is learnt, the inflation stops and P shrinks back to the plain filter's
    assert trace_infl[-1] == pytest.approx(trace_plain[-1], rel=0.05)
    assert err_infl[-1] < 0.1


if __name__ == "__main__" and "--record" in sys.argv:
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    np.savez(REFERENCE, **default_runs())
    print(f"wrote {REFERENCE}")
