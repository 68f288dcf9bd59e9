"""The Ocp's error-model term equals the ErrorModel's own prediction."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.trig_features import TrigFeatures
from robot_stack.mpc.ocp import Ocp


def _model() -> ErrorModel:
    feats = TrigFeatures(np.array([[0.5, 1.0], [2.0, -0.3]]))
    comps = [ComponentModel(feats, np.ones(4), [0.1], prior_mean=np.array([1.0, -2.0, 0.5, 0.25])),
             ComponentModel(feats, np.ones(4), [0.1], prior_mean=np.array([0.0, 3.0, -1.0, 2.0]))]
    return ErrorModel(comps, input_names=["q", "f"], output_names=["a", "b"])


def test_error_term_matches_error_model_predict_with_inputs_in_z():
    ocp = Ocp("err", ["q", "v", "w"], ["f"])
    ocp.set_dynamics(ca.vertcat(ocp.x[1], -ocp.x[0], ocp.u[0]))
    model = _model()
    B_e = np.array([[0.0, 0.0], [1.0, 0.5], [0.0, 2.0]])
    k = ocp.add_error_model(model, B_e=B_e)          # z = [q (state), f (input)], K = prior mean
    assert k.shape == (8, 1)
    f = ca.Function("f", [ocp.x, ocp.u, ocp.p], [ocp.dynamics()])
    rng = np.random.default_rng(0)
    for _ in range(4):
        x, u = rng.normal(size=3), rng.normal(size=1)
        e, _ = model.predict(np.array([[x[0], u[0]]]))
        expected = np.array([x[1], -x[0], u[0]]) + B_e @ np.asarray(e).ravel()
        got = np.asarray(f(x, u, ocp.default_parameters())).ravel()
        np.testing.assert_allclose(got, expected, atol=1e-12)


def test_error_model_term_validation():
    ocp = Ocp("err", ["q", "v"], ["f"])
    with pytest.raises(ValueError, match="exactly one of target_states and B_e"):
        ocp.add_error_model(_model())
    with pytest.raises(KeyError, match="neither a state"):
        ocp.add_error_model(_model(), target_states=["q", "v"], z_names=["q", "missing"])
    with pytest.raises(ValueError, match="target_states needs 2 names"):
        ocp.add_error_model(_model(), target_states=["q"])
