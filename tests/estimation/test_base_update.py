"""The generated all-stance tick (base_update.py) equals the estimator's numpy form to rounding."""

from __future__ import annotations

import numpy as np

import estimation_reference as ref
from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import FloatingBaseEstimator

BASE_CONFIG = repo_configs_dir() / "estimation" / "b1_z1_base.toml"


def test_all_stance_function_equals_the_numpy_form_on_recorded_readings():
    """Rule "all" runs the generated function; rule "input" with every foot in stance runs the
    numpy form of the same filter: equal to 1e-12 of each quantity's scale on every tick."""
    inputs, _ = ref.load()
    compiled = FloatingBaseEstimator.from_config(Config.load(BASE_CONFIG))
    numpy_form = FloatingBaseEstimator.from_config(
        Config.load(BASE_CONFIG).with_overrides(["base_estimator.contact.rule='input'"]))
    assert compiled._stance_update is not None and numpy_form._stance_update is None
    states, covs, want_states, want_covs = [], [], [], []
    for i, t in enumerate(inputs["stamp"]):
        s = {k: inputs[k][i] for k in ref.SENSOR_KEYS}
        a = compiled.step(float(t), s)
        b = numpy_form.step(float(t), {**s, "stance_mask": np.ones(4, dtype=bool)})
        np.testing.assert_array_equal(a["q"][3:], b["q"][3:])     # orientation and joints: the same code
        states.append(compiled.state.copy())
        covs.append(compiled.covariance.copy())
        want_states.append(numpy_form.state.copy())
        want_covs.append(numpy_form.covariance.copy())
    x, x_ref, P, P_ref = map(np.array, (states, want_states, covs, want_covs))
    assert np.all(np.abs(x - x_ref) <= 1e-12 * np.abs(x_ref).max(axis=0))
    assert np.all(np.abs(P - P_ref) <= 1e-12 * np.abs(P_ref).max(axis=0))
    np.testing.assert_array_equal(P[-1], P[-1].T)                 # exactly symmetric
    assert np.abs(x_ref[:, 3:6]).max() > 1e-3                      # the base does move (m/s)
