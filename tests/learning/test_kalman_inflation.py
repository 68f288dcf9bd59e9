"""KalmanAdapter's adaptive process noise (covariance inflation on inconsistent innovations).

The default adapter (inflation off) is compared bit for bit with K and P recorded from
the adapter before the option existed (tests/learning/data/kalman_default_reference.npz,
written by `python tests/learning/test_kalman_inflation.py --record`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from robot_stack.learning import ComponentModel, ErrorModel, KalmanAdapter, TrigFeatures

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


if __name__ == "__main__" and "--record" in sys.argv:
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    np.savez(REFERENCE, **default_runs())
    print(f"wrote {REFERENCE}")
