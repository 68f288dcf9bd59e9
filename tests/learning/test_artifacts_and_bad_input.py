import json
import subprocess
import sys

import numpy as np
import pytest

from robot_stack.learning import (ComponentModel, ErrorModel, KalmanAdapter, MLPFeatures, TaskData,
                                  TrigFeatures, ConstantFeatures, fit_multitask, fit_offset, fit_singletask)

from conftest import sine_tasks


def three_kind_model():
    comps = [ComponentModel(TrigFeatures(np.array([[1.0 / 3.0, 0.1], [2.7, -1.1]]), bias=True),
                            prior_var=np.array([0.1, 2.0, 1.0 / 7.0, 3.0, 0.5]), noise_var=[0.01, 0.02]),
             ComponentModel(MLPFeatures(2, (5, 4), 3, seed=2), prior_var=np.ones(3), noise_var=[0.3, 0.1]),
             ComponentModel(ConstantFeatures(2), prior_var=[4.0], noise_var=[0.5, 0.5], prior_mean=[-1.6])]
    return ErrorModel(comps, input_names=["q", "qd"], output_names=["a", "b", "c"], task_names=["t1", "t2"],
                      method="test", info={"note": "round trip"})


def test_save_load_round_trip_is_exact(tmp_path, rng):
    m = three_kind_model()
    path = tmp_path / "model.json"
    m.save(path)
    m2 = ErrorModel.load(path)
    z = rng.normal(size=(20, 2))
    for a, b in zip(m.predict(z), m2.predict(z)):
        np.testing.assert_array_equal(a, b)
    assert m2.input_names == ["q", "qd"] and m2.task_names == ["t1", "t2"] and m2.method == "test"
    a1, a2 = KalmanAdapter(m, 1e-4, 0.1), KalmanAdapter(m2, 1e-4, 0.1)
    y = rng.normal(size=(20, 3))
    a1.update(z, y)
    a2.update(z, y)
    for x, w in zip(a1.predict(z), a2.predict(z)):
        np.testing.assert_array_equal(x, w)


def test_unknown_version_or_kind_fails_clearly(tmp_path):
    d = three_kind_model().to_dict()
    d["format_version"] = 99
    p = tmp_path / "v.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="version 99"):
        ErrorModel.load(p)
    d = three_kind_model().to_dict()
    d["components"][0]["features"]["kind"] = "wavelet"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="unknown feature kind 'wavelet'"):
        ErrorModel.load(p)
    p.write_text('{"format": "something.else"}')
    with pytest.raises(ValueError, match="not a robot_stack error-model file"):
        ErrorModel.load(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        ErrorModel.load(p)


def test_task_data_file_round_trip(tmp_path, rng):
    t = TaskData(rng.normal(size=(30, 2)), rng.normal(size=(30, 2)), "door_1.6kg", t=np.arange(30) * 0.01,
                 input_names=["alpha", "alpha_dot"], output_names=["alpha_ddot", "x"],
                 train_mask=np.arange(30) % 2 == 0)
    t.save(tmp_path / "t.npz")
    u = TaskData.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(u.z, t.z)
    np.testing.assert_array_equal(u.y, t.y)
    np.testing.assert_array_equal(u.train_mask, t.train_mask)
    assert (u.name, u.input_names, u.output_names) == (t.name, t.input_names, t.output_names)
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(ValueError, match="bad.npz"):
        TaskData.load(tmp_path / "bad.npz")


@pytest.mark.parametrize("z, y, match", [
    (np.array([[0.1], [np.nan]]), np.array([1.0, 2.0]), "z contains 1 NaN"),
    (np.array([[0.1], [0.2]]), np.array([1.0, np.inf]), "y contains 1 NaN"),
    (np.zeros((3, 1)), np.zeros(4), "z has 3 rows but y has 4"),
    (np.zeros((0, 1)), np.zeros(0), "is empty"),
])
def test_bad_task_data(z, y, match):
    with pytest.raises(ValueError, match=match):
        TaskData(z, y, "bad")


def test_bad_training_arguments():
    tasks = sine_tasks([[(1.0, 1.0, 0.0)], [(2.0, 1.0, 0.0)]], n=30)
    other = TaskData(np.zeros((10, 2)), np.zeros(10), "wide")
    with pytest.raises(ValueError, match="n_frequencies"):
        fit_multitask(tasks, 0)
    with pytest.raises(ValueError, match="input dimension 2"):
        fit_multitask(tasks + [other], 2)
    with pytest.raises(ValueError, match="tasks is empty"):
        fit_offset([])
    with pytest.raises(ValueError, match="task must be one TaskData"):
        fit_singletask(tasks, 1)
    with pytest.raises(ValueError, match="unique"):
        fit_offset([tasks[0], tasks[0]])
    with pytest.raises(ValueError, match="z must have shape"):
        three_kind_model().predict(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="NaN"):
        three_kind_model().predict(np.array([[np.nan, 0.0]]))


def test_train_command_writes_a_loadable_model(tmp_path):
    tasks = sine_tasks([[(1.0, 1.0, 0.0)], [(1.0, 0.0, 1.0)]], n=80, hi=2.0)
    (tmp_path / "data").mkdir()
    for t in tasks:
        t.save(tmp_path / "data" / f"{t.name}.npz")
    cfg = tmp_path / "train.toml"
    cfg.write_text('[data]\nfiles = ["data/*.npz"]\n[model]\nmethod = "multitask"\nn_frequencies = 1\n'
                   '[model.options]\nn_restarts = 1\n[output]\npath = "out/model.json"\n')
    res = subprocess.run([sys.executable, "-m", "robot_stack", "train", str(cfg)], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "restart 1/1" in res.stdout and "val NLL" in res.stdout
    m = ErrorModel.load(tmp_path / "out" / "model.json")
    assert abs(m.components[0].features.omega[0, 0] - 1.0) < 0.02
    # a bad config names the key
    cfg.write_text('[data]\nfiles = ["data/*.npz"]\n[model]\nmethod = "magic"\n[output]\npath = "m.json"\n')
    res = subprocess.run([sys.executable, "-m", "robot_stack", "train", str(cfg)], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2 and "model.method" in res.stderr


def test_task_data_meta_round_trips_and_files_without_it_read_as_empty(tmp_path):
    rng = np.random.default_rng(1)
    t = TaskData(z=rng.normal(size=(5, 1)), y=rng.normal(size=(5, 1)), name="a",
                 meta={"scenario": "b1_z1_door", "seed": 3, "task_fingerprint": "00ff"})
    t.save(tmp_path / "a.npz")
    assert TaskData.load(tmp_path / "a.npz").meta == {"scenario": "b1_z1_door", "seed": 3, "task_fingerprint": "00ff"}
    TaskData(z=t.z, y=t.y, name="b").save(tmp_path / "b.npz")
    with np.load(tmp_path / "b.npz") as f:
        assert "meta_json" not in f.files
    assert TaskData.load(tmp_path / "b.npz").meta == {}
