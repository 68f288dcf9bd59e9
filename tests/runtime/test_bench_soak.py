"""`robot-stack bench soak`: RSS sampling, per-minute figures, the verdict on constructed data, the
door's periodic reference, and (slow) one 60 s run of the door set."""

import argparse
import json
import os
import sys

import numpy as np
import pytest

from robot_stack.bench import soak
from robot_stack.config import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOOR = os.path.join(ROOT, "configs", "launch", "b1_z1_door.toml")


def _rss(first_kib: int, end_kib: int) -> dict:
    return soak.rss_summary([(0.0, first_kib // 2), (60.0, first_kib), (120.0, None), (179.5, end_kib)], 60.0)


def _minutes(p99s: list[float], ticks: int = 24000) -> list[dict]:
    return [{"minute": k + 1, "ticks": ticks, "compute_p50_ms": 0.5 * p, "compute_p99_ms": p, "late_ticks": 0,
             "latency_ms": {}} for k, p in enumerate(p99s)]


def test_rss_at_the_first_minute_is_the_sample_nearest_it_and_the_end_is_the_last():
    r = soak.rss_summary([(0.0, 100), (50.0, 200), (60.0, 300), (70.0, 310), (119.5, 330), (120.0, None)], 60.0)
    assert (r["first_minute_t_s"], r["first_minute_kib"]) == (60.0, 300)
    assert (r["end_t_s"], r["end_kib"]) == (119.5, 330)          # a gone process's None is skipped
    assert r["growth"] == pytest.approx(0.1)
    assert soak.rss_summary([(0.0, None)], 60.0)["growth"] is None


def test_six_percent_rss_growth_fails_and_four_percent_passes():
    minutes = {"wbc": _minutes([1.0, 1.1, 1.2])}
    ok = soak.verdict({"plant": _rss(100_000, 104_000)}, minutes, 0)
    assert ok["pass"] and ok["failures"] == []
    bad = soak.verdict({"plant": _rss(100_000, 104_000), "mpc": _rss(200_000, 212_000)}, minutes, 0)
    assert not bad["pass"]
    assert len(bad["failures"]) == 1 and bad["failures"][0].startswith("mpc: RSS grew 6.0 %")
    # exactly 5 % is not "< 5 %"
    assert not soak.verdict({"plant": _rss(100_000, 105_000)}, minutes, 0)["pass"]


def test_a_minute_whose_compute_p99_doubles_fails():
    rss = {"plant": _rss(100_000, 100_500)}
    assert soak.verdict(rss, {"mpc": _minutes([5.0, 9.9, 6.0])}, 0)["pass"]
    v = soak.verdict(rss, {"mpc": _minutes([5.0, 6.0, 10.0, 7.0]), "wbc": _minutes([1.0, 1.0, 1.0, 1.0])}, 0)
    assert not v["pass"]
    assert v["failures"] == ["mpc: minute 3 compute p99 10.000 ms >= 2 x the first minute's 5.000 ms"]


def test_an_empty_minute_a_missing_rss_or_a_failed_set_fails():
    rss = {"plant": _rss(100_000, 100_000)}
    empty = _minutes([1.0, 1.0])
    empty[1].update(ticks=0, compute_p50_ms=None, compute_p99_ms=None)
    assert "wbc: no ticks in minute(s) 2" in soak.verdict(rss, {"wbc": empty}, 0)["failures"]
    assert not soak.verdict({"plant": soak.rss_summary([], 60.0)}, {"wbc": _minutes([1.0, 1.0])}, 0)["pass"]
    failed = soak.verdict(rss, {"wbc": _minutes([1.0, 1.0])}, 1)
    assert failed["failures"] == ["the set did not run to the end (exit code 1)"]
    assert not soak.verdict(rss, {"wbc": _minutes([1.0, 1.0])}, None)["pass"]   # killed on the timeout


def test_ticks_are_binned_by_wall_minute_and_the_tail_joins_the_last_minute():
    wall = np.concatenate([np.linspace(0.0, 59.99, 100), np.linspace(60.0, 119.99, 100), [120.2, 120.4]])
    compute = np.concatenate([np.full(100, 1.0), np.full(100, 3.0), [3.0, 3.0]])
    miss = np.zeros(wall.size)
    miss[[5, 150, 201]] = 1.0
    lat = {"b1_z1/plan": {"value": np.array([0.5, 0.7, 2.0]), "wall_time": np.array([10.0, 20.0, 90.0])}}
    rows = soak.node_minutes({"value": compute, "wall_time": wall}, {"value": miss, "wall_time": wall}, lat,
                             60.0, soak.window_count(120.4, 60.0))
    assert [r["minute"] for r in rows] == [1, 2]
    assert [r["ticks"] for r in rows] == [100, 102]
    assert [r["late_ticks"] for r in rows] == [1, 2]
    assert rows[0]["compute_p99_ms"] == pytest.approx(1.0) and rows[1]["compute_p50_ms"] == pytest.approx(3.0)
    assert rows[0]["latency_ms"]["b1_z1/plan"]["p50"] == pytest.approx(0.6)
    assert rows[1]["latency_ms"]["b1_z1/plan"]["p99"] == pytest.approx(2.0)
    none = soak.node_minutes({}, None, {}, 60.0, 2)
    assert [r["ticks"] for r in none] == [0, 0] and none[0]["compute_p99_ms"] is None


def test_the_sampling_schedule_the_names_and_the_overrides():
    assert soak.sample_times(60.0, 10.0) == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 59.5]
    assert soak.sample_times(1800.0, 10.0)[-2:] == [1790.0, 1799.5]
    assert soak.process_names({"plant": 11, "estimator": 12, "wbc": 12}) == {"plant": 11, "estimator+wbc": 12}
    sets = soak.scenario_overrides(DOOR, 8.0)
    assert sets == [f'nodes.{n}.params.overrides=["reference.period_s=8"]' for n in ("plant", "estimator", "mpc", "wbc")]
    assert soak.scenario_overrides(DOOR, 0.0) == []
    assert soak.read_rss_kib(os.getpid()) > 0
    assert soak.read_rss_kib(2 ** 22 + 12345) is None


def test_the_tables_name_every_process_and_node():
    rss = {"_launcher": {"pid": 1, **_rss(100_000, 101_000)}, "plant": {"pid": 2, **soak.rss_summary([], 60.0)}}
    text = "\n".join(soak.format_rss(rss, 60.0))
    assert "_launcher" in text and "+1.00%" in text and "plant" in text
    minutes = {"plant": _minutes([0.7, 0.8]), "mpc": _minutes([6.0, 6.5])}
    table = soak.format_minutes(minutes)
    assert "plant p50/p99 ms late" in table[0] and "mpc p50/p99 ms late" in table[0]
    assert table[3].split("|")[0].strip() == "2" and "3.250/6.500" in table[3]


def test_sampling_a_stand_in_launcher_and_its_timeout():
    script = ("import json, os, time\n"
              "print('[launch] READY ' + json.dumps({'pids': {'a': os.getpid()}, 't0': time.monotonic() + 0.1}),"
              " flush=True)\n"
              "time.sleep(1.2)\n")
    code, pids, samples, out = soak.run_and_sample([sys.executable, "-c", script], 1.0, 0.2, 10.0, say=lambda s: None)
    assert code == 0 and set(pids) == {soak.LAUNCHER, "a"} and pids["a"] == pids[soak.LAUNCHER]
    assert [t for t, _ in samples["a"]] == pytest.approx([0.0, 0.2, 0.4, 0.5])   # the last 0.5 s before the end
    assert all(v and v > 0 for _, v in samples["a"])
    code, pids, samples, _ = soak.run_and_sample([sys.executable, "-c", "import time; time.sleep(30)"], 1.0, 0.2,
                                                 0.5, say=lambda s: None)
    assert code is None and pids == {} and samples == {}


def test_the_result_is_written_beside_the_recording(tmp_path):
    path = soak.write_result(tmp_path, {"verdict": {"pass": False}, "p99": np.float64(1.5)})
    assert path == tmp_path / "soak.json"
    assert json.loads(path.read_text()) == {"verdict": {"pass": False}, "p99": 1.5}


def test_bad_arguments_are_refused(tmp_path, capsys):
    base = dict(duration=100.0, config=DOOR, reference_period_s=8.0, rss_period_s=10.0, window_s=60.0, set=[],
                out=str(tmp_path), timeout_s=10.0, json=False)
    assert soak.run(argparse.Namespace(**base)) == 2
    assert "at least two windows" in capsys.readouterr().err
    assert soak.run(argparse.Namespace(**{**base, "duration": 200.0, "config": str(tmp_path / "no.toml")})) == 2
    assert "no such config" in capsys.readouterr().err


# -- the door's periodic reference ---------------------------------------------------------------

def test_the_periodic_door_reference_opens_and_closes_and_the_default_is_unchanged():
    from robot_stack.scenarios.b1_z1_door.door_object import door_reference, reference_points

    pts = reference_points([[0.0, 0.0], [0.5, 0.0], [2.75, 0.45]])
    t = np.array([-1.0, 0.25, 1.625, 2.75, 5.375, 8.0, 9.625, 10.75, 800.0 + 1.625])
    a, ad = door_reference(pts, t, 8.0)
    np.testing.assert_allclose(a, [0.0, 0.0, 0.225, 0.45, 0.225, 0.0, 0.225, 0.45, 0.225], atol=1e-12)
    np.testing.assert_allclose(ad, [0.0, 0.0, 0.2, -0.45 / 5.25, -0.45 / 5.25, 0.0, 0.2, -0.45 / 5.25, 0.2],
                               atol=1e-12)
    dense = np.linspace(-2.0, 50.0, 5001)
    held, held_rate = door_reference(pts, dense)
    for got, want in zip(door_reference(pts, dense, 0.0), (held, held_rate)):
        assert np.array_equal(got, want)                      # period 0: the held reference, bit for bit
    np.testing.assert_array_equal(held[dense >= 2.75], 0.45)
    with pytest.raises(ValueError, match="period_s"):
        door_reference(pts, t, 2.0)


def test_the_period_is_a_checked_setting_off_by_default():
    from robot_stack.scenarios import scenario
    from robot_stack.scenarios.b1_z1_door.door_settings import DoorScenarioSettings

    assert DoorScenarioSettings.load([])[0].reference.period_s == 0.0
    assert "period_s" not in scenario("b1_z1_door").config(()).to_dict()["reference"]   # the file is as it was
    assert DoorScenarioSettings.load(["reference.period_s=8"])[0].reference.period_s == 8.0
    with pytest.raises(ConfigError, match="reference.period_s"):
        DoorScenarioSettings.load(["reference.period_s=2.5"])
    with pytest.raises(ConfigError, match="reference.period_s"):
        DoorScenarioSettings.load(["reference.period_s=-1"])


# -- one short soak of the door set --------------------------------------------------------------

@pytest.mark.slow
def test_a_60_s_soak_of_the_door_set_samples_rss_and_reports_per_minute(tmp_path, capsys):
    from robot_stack.runtime.inspect_recording import read_recording

    args = argparse.Namespace(duration=60.0, config=DOOR, reference_period_s=8.0, rss_period_s=10.0, window_s=20.0,
                              set=[], out=str(tmp_path), timeout_s=240.0, json=True)
    code = soak.run(args)
    out = capsys.readouterr().out
    result = json.loads(out.strip().splitlines()[-1])
    assert code == (0 if result["verdict"]["pass"] else 1)   # the verdict on a shared machine is not asserted
    assert result["exit_code"] == 0
    assert set(result["rss"]) == {soak.LAUNCHER, "plant", "estimator", "mpc", "wbc"}
    for r in result["rss"].values():
        assert [t for t, _ in r["samples"]] == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 59.5]
        assert r["first_minute_t_s"] == 20.0 and r["end_t_s"] == 59.5 and r["end_kib"] > 10_000
    for node, rows in result["minutes"].items():
        assert len(rows) == 3 and all(r["ticks"] > 0 for r in rows), node
    assert "verdict: " in out and "machine: " in out and "RSS per process" in out
    assert json.loads((tmp_path / "soak.json").read_text())["verdict"] == result["verdict"]
    # the door's reference went open -> closed -> open
    ref = read_recording(result["recording"]).scalars["/nodes/mpc/scalars/object_ref_0"]
    t, a = ref["sim_time"], ref["value"]
    assert a[(t > 2.5) & (t < 3.5)].max() > 0.4 and np.abs(a[(t > 8.0) & (t < 8.6)]).min() < 0.01
    assert a[(t > 50.5) & (t < 51.5)].max() > 0.4
