"""The sin + exp tasks of Table III: (a, b) overrides reach the plant, ground truth matches it."""

from pathlib import Path

import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.scenarios import scenario
from robot_stack.scenarios.b1_z1_load import sin_exp as se


def scenario_settings(overrides=()):
    return scenario("b1_z1_load").settings(list(overrides))


def test_task_overrides_set_the_plant_force_and_the_ground_truth_matches_it():
    from sim_bridge.plant import Plant

    settings = scenario_settings()
    ab = (-2.5, 3.0)
    over = se.task_overrides(settings, ab)
    plant = Plant(settings.sin_exp.task, seed=0, **over)
    out = plant.step(0.0, {})
    out = plant.step(plant.dt, {})
    z0, vz = float(out["sensors"]["object_q"][2]), float(out["sensors"]["object_v"][2])
    force = float(out["ground_truth"]["disturbance"][0])
    # the plant's force at the (noisy-measured) load state, up to the sensor noise's effect
    want = -2.5 * np.sin(-2 * np.pi * -3.0 * z0) + 3.0 * np.exp(z0 + vz)
    assert force == pytest.approx(want, abs=0.3)
    controller = se.make_controller("ground_truth", settings, ab, Path.cwd(), print)
    assert not controller.adapt
    e = controller.error_model.components[0].features.numpy(np.array([[z0, vz]])) @ controller.k0
    assert float(e[0]) * settings.model.load_mass_kg == pytest.approx(want, rel=1e-12)


def test_collection_ends_at_a_runaway():
    z = np.column_stack([np.linspace(0.7, 1.0, 6), [0.1, -0.2, 0.5, 1.6, 5.9, 0.0]])
    assert se.until_runaway(z, 1.0) == 3
    assert se.until_runaway(z, 10.0) == 6
    with pytest.raises(ValueError, match="max_speed_m_s"):
        se.until_runaway(z, 0.0)


def test_names_pairs_and_bad_input():
    settings = scenario_settings()
    assert se.task_name((6.0, -8.0)) == "sin_exp_a6.00_b-8.00"
    assert len(se.pairs(settings, "training_ab")) == 15 and se.pairs(settings, "test_ab") == [(6.0, -8.0)]
    # a malformed row is refused when the config is read (the typed [sin_exp] settings)
    with pytest.raises(ConfigError, match="sin_exp.test_ab"):
        scenario_settings(["sin_exp.test_ab=[[1.0]]"])
    with pytest.raises(ValueError, match="unknown sin_exp controller 'mpc'"):
        se.make_controller("mpc", settings, (1.0, 1.0), Path.cwd(), print)
    with pytest.raises(ValueError, match="load_force_sine_exp"):
        se.task_overrides(scenario_settings(['sin_exp.task="load_sin_w2"']), (1.0, 1.0))
    nominal = se.make_controller("nominal", settings, (1.0, 1.0), Path.cwd(), print)
    assert nominal.error_model.input_names == ["load_z", "load_vz"] and not nominal.adapt
    assert np.all(nominal.k0 == 0)


@pytest.mark.slow
def test_ground_truth_closed_loop_on_the_sin_exp_test_task_beats_nominal():
    """The exact model in the MPC: through the 15 cm step at 1 s under the ~-18 N disturbance
    its cost is a fraction of the nominal MPC's (which does not model the disturbance), and
    its error prediction is the plant's force / m."""
    settings = scenario_settings()
    ab = (6.0, -8.0)
    out = {}
    for name in ("ground_truth", "nominal"):
        r = se.run(settings, se.make_controller(name, settings, ab, Path.cwd(), print), ab, 2.0)
        out[name] = (r, scenario("b1_z1_load").summarise(settings, r))
    gt, nom = out["ground_truth"][1], out["nominal"][1]
    assert not gt["fell"] and gt["mpc_failures"] == 0
    assert nom["closed_loop_cost"] > 3 * gt["closed_loop_cost"]
    assert nom["tracking_rmse_z"] > 2 * gt["tracking_rmse_z"]
    r = out["ground_truth"][0]
    np.testing.assert_allclose(r.e_pred[r.t_s > 0.2], r.disturbance[r.t_s > 0.2], atol=1.0)
