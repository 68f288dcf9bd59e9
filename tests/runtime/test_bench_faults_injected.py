"""`robot-stack bench faults`, the rows of injected faults, the CPU hog and the launcher's kill:
their launch configs, figures and verdicts on constructed recordings."""

from __future__ import annotations

import json
import os
from collections import defaultdict

import numpy as np
import pytest

from robot_stack.bench import faults as fb
from robot_stack.runtime.inspect_recording import RecordingData

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOOR = os.path.join(ROOT, "configs", "launch", "b1_z1_door.toml")
ROW = {f.name: f for f in fb.faults()}
T0 = 1000.0
FAULT_S = 4.0
WALL = np.arange(0, 10.0, 0.0025) + 1e-4          # 400 Hz ticks
BATCH = np.arange(0.1, 10.0, 0.1)                  # a telemetry batch every 0.1 s


def _series(wall, value) -> dict:
    return {"wall_time": np.asarray(wall, float), "value": np.asarray(value, float)}


def _spec() -> dict:
    from robot_stack.runtime.launch_config import load_launch_config

    return load_launch_config(DOOR).to_dict()


def _ramp(total: float, start: float = FAULT_S, stop: float = FAULT_S + fb.WINDOW_S) -> np.ndarray:
    """A cumulative counter rising evenly from 0 at `start` to `total` at `stop`, at the batches."""
    return np.clip((BATCH - start) / (stop - start), 0.0, 1.0) * total


def _data(*, z_below_plan: float = 0.0, plan_dip: float = 0.0, events=(), lost_rows: int = 0) -> RecordingData:
    """A door run whose plan dips by plan_dip at 5 s and whose base follows it, z_below_plan lower."""
    d = RecordingData()
    d.logs = defaultdict(list)
    d.logs["/launch/events"].extend(events)
    plan = 0.52 - plan_dip * np.exp(-((WALL - 5.0) / 0.2) ** 2)
    z = plan - np.where((WALL > FAULT_S) & (WALL < 6.0), z_below_plan, 0.0)
    d.scalars["/nodes/mpc/scalars/base_plan_z"] = _series(WALL, plan)
    d.scalars["/nodes/plant/scalars/base_z"] = _series(WALL, z)
    d.scalars["/nodes/plant/scalars/body_contact"] = _series(WALL, np.zeros_like(WALL))
    d.scalars["/nodes/plant/scalars/hold_active"] = _series(WALL, np.zeros_like(WALL))
    d.scalars["/nodes/plant/scalars/hold_ticks"] = _series(WALL, np.zeros_like(WALL))
    for n in ("plant", "estimator", "mpc", "wbc"):
        d.scalars[f"/nodes/{n}/timing/compute_ms"] = _series(WALL, np.ones_like(WALL))
        d.documents[f"/nodes/{n}/summary"] = json.dumps({"ticks": WALL.size + (lost_rows if n == "mpc" else 0)})
    return d


def _counter(d: RecordingData, entity: str, values) -> None:
    d.scalars[entity] = _series(BATCH, values)


def _junk_on_tau(d: RecordingData, injected: float, counted: float, published: float, accepted: float) -> None:
    _counter(d, "/nodes/wbc/faults/b1_z1/tau/corrupted", _ramp(injected))
    _counter(d, "/nodes/wbc/outputs/b1_z1/tau/published", _ramp(published, 0.0, 10.0))
    _counter(d, "/nodes/plant/inputs/b1_z1/tau/rejected", _ramp(counted))
    _counter(d, "/nodes/plant/inputs/b1_z1/tau/accepted", _ramp(accepted, 0.0, 10.0))


def _run() -> dict:
    return {"ready": {"t0": T0}, "fault_monotonic": T0 + FAULT_S, "exit_code": 0}


def _evaluate(name: str, d: RecordingData, run: dict | None = None) -> dict:
    return fb.evaluate_disturbance(ROW[name], run or _run(), d, _spec(), fb.WINDOW_S, 1.0)


@pytest.mark.parametrize("name", [f.name for f in fb.injected_faults() if f.how == "inject"])
def test_every_inject_row_gives_a_launch_config_the_runtime_accepts(tmp_path, name):
    from robot_stack.runtime.launch_config import load_launch_config

    path = tmp_path / f"{name}.toml"
    path.write_text(open(DOOR, encoding="utf-8").read() + fb.fault_tables(ROW[name], 4.0, 7.0), encoding="utf-8")
    spec = load_launch_config(path)
    assert set(spec.faults) == {topic for topic, _ in ROW[name].inject}
    assert all(f.active and (f.start_s, f.stop_s) == (4.0, 7.0) for f in spec.faults.values())


def test_a_junk_flood_passes_when_every_junk_message_is_counted_and_the_valid_ones_are_used():
    d = _data()
    _junk_on_tau(d, 3000, 3000, 4000, 3990)
    r = _evaluate("nan-tau", d)
    assert r["pass"], r["failures"]
    (c,) = r["counts"]
    assert (c["receiver"], c["kind"], c["injected"], c["counted"]) == ("plant", "junk", 3000, 3000)
    assert c["valid_used"] == pytest.approx(0.9975)
    assert (r["injected"], r["counted"]) == (3000, 3000)


@pytest.mark.parametrize("counted, accepted, text", [
    (2990, 3990, "injected 3000 (junk), counted 2990"),
    (3000, 3900, "valid used 97.50 %"),
])
def test_a_junk_flood_fails_on_an_uncounted_message_or_starved_valid_ones(counted, accepted, text):
    d = _data()
    _junk_on_tau(d, 3000, counted, 4000, accepted)
    r = _evaluate("nan-tau", d)
    assert not r["pass"] and any(text in f for f in r["failures"]), r["failures"]


def test_the_base_drop_is_taken_below_the_plan():
    d = _data(plan_dip=0.04)             # the plan lowers the base by 4 cm; the base follows it
    _junk_on_tau(d, 3000, 3000, 4000, 4000)
    r = _evaluate("nan-tau", d)
    assert r["pass"] and r["base_drop_cm"] == pytest.approx(0.0, abs=1e-9)
    d = _data(plan_dip=0.04, z_below_plan=0.025)
    _junk_on_tau(d, 3000, 3000, 4000, 4000)
    r = _evaluate("nan-tau", d)
    assert r["base_drop_cm"] == pytest.approx(2.5) and "base 2.5 cm below the plan > 2 cm" in r["failures"]


def test_loss_rows_compare_the_drops_with_the_gaps_each_receiver_saw():
    d = _data()
    for topic, pub, receivers in (("b1_z1/sensors", "plant", ["estimator"]), ("b1_z1/estimate", "estimator", ["mpc", "wbc"]),
                                  ("b1_z1/plan", "mpc", ["estimator", "wbc"]), ("b1_z1/tau", "wbc", ["plant"])):
        _counter(d, f"/nodes/{pub}/faults/{topic}/dropped", _ramp(120))
        _counter(d, f"/nodes/{pub}/outputs/{topic}/published", _ramp(1200))
        for rec in receivers:
            _counter(d, f"/nodes/{rec}/inputs/{topic}/accepted", _ramp(1200 - 120 - (30 if rec == "wbc" else 0)))
    r = _evaluate("loss-10pct", d)
    bad = [f for f in r["failures"] if "-> wbc" in f]
    assert len(bad) == 2 and len(r["failures"]) == 2, r["failures"]   # the WBC missed 30 more than were dropped


def test_copies_must_each_be_refused():
    d = _data()
    for topic, pub, receivers in (("b1_z1/sensors", "plant", ["estimator"]), ("b1_z1/estimate", "estimator", ["mpc", "wbc"]),
                                  ("b1_z1/plan", "mpc", ["estimator", "wbc"]), ("b1_z1/tau", "wbc", ["plant"])):
        _counter(d, f"/nodes/{pub}/faults/{topic}/duplicated", _ramp(100))
        for rec in receivers:
            _counter(d, f"/nodes/{rec}/inputs/{topic}/rejected", _ramp(100 if rec != "plant" else 90))
    r = _evaluate("duplicate", d)
    assert r["failures"] == ["b1_z1/tau -> plant: injected 100 (copies), counted 90"]


def test_a_declared_failure_lost_rows_or_a_stopped_set_fail_a_row():
    d = _data(events=[("ERROR", "node wbc (pid 1) failed: no heartbeat for 600.0 ms (hung); SIGKILL")], lost_rows=3)
    _junk_on_tau(d, 10, 10, 4000, 4000)
    r = _evaluate("nan-tau", d)
    assert any("declared failed" in f for f in r["failures"]) and "mpc: 3 telemetry rows lost" in r["failures"]
    r = _evaluate("hog-cpu0", _data(), {**_run(), "exit_code": None})
    assert r["failures"] == ["the set did not run to the end"]
    assert _evaluate("hog-cpu1", _data())["pass"]


def test_the_killed_launcher_row_wants_no_orphan_and_a_recording_close_to_the_kill():
    d = _data()
    d.scalars = {k: {"wall_time": v["wall_time"][v["wall_time"] < 3.5], "value": v["value"][v["wall_time"] < 3.5]}
                 for k, v in d.scalars.items()}
    run = {**_run(), "orphans": []}
    r = _evaluate("kill-launcher", d, run)
    assert r["pass"] and r["flush_lag_s"] == pytest.approx(FAULT_S - 3.4976, abs=1e-3)
    assert not _evaluate("kill-launcher", d, {**run, "orphans": [4242]})["pass"]
    r = fb.evaluate_disturbance(ROW["kill-launcher"], run, None, {}, fb.WINDOW_S, 1.0)
    assert r["failures"] == ["the recording is unreadable or holds no telemetry"]
    d.scalars = {k: {"wall_time": v["wall_time"][v["wall_time"] < 2.5], "value": v["value"][v["wall_time"] < 2.5]}
                 for k, v in d.scalars.items()}
    r = _evaluate("kill-launcher", d, run)
    assert not r["pass"] and "1.50 s before the kill" in r["failures"][0]


def test_the_table_shows_injected_and_counted():
    d = _data()
    _junk_on_tau(d, 3000, 3000, 4000, 4000)
    line = fb.format_table([_evaluate("nan-tau", d)])[2]
    assert line.startswith("nan-tau") and "3000/3000" in line and line.endswith("PASS")


def test_the_counts_start_before_the_window_so_no_snapshot_splits_its_first_messages():
    """A batch's counters stand at its last row's wake-up but are taken at the tick's end: here
    the receiver's batch at 3.99 s already holds 3 refusals of junk sent from 4.0 s."""
    d = _data()
    _junk_on_tau(d, 3000, 3000, 4000, 4000)
    after = BATCH > 4.0
    d.scalars["/nodes/plant/inputs/b1_z1/tau/rejected"] = _series(np.concatenate([[3.99], BATCH[after]]),
                                                                  np.concatenate([[3.0], _ramp(3000)[after]]))
    r = _evaluate("nan-tau", d)
    assert r["pass"], r["failures"]
    assert (r["injected"], r["counted"]) == (3000, 3000)


def test_the_valid_fraction_takes_the_published_count_at_the_receivers_own_points():
    """The receiver's last batch is 10 ms before the publisher's at the start of the counts and
    90 ms before it at their end (every published message taken): compared at each node's own
    points, the receiver would seem to have taken 80 ms of messages fewer than were published."""
    d = _data()
    rate = 400.0
    _counter(d, "/nodes/wbc/faults/b1_z1/tau/corrupted", _ramp(3000))
    _counter(d, "/nodes/plant/inputs/b1_z1/tau/rejected", _ramp(3000))
    _counter(d, "/nodes/wbc/outputs/b1_z1/tau/published", rate * BATCH)
    wall = np.concatenate([np.arange(0.09, 3.5, 0.1), np.arange(3.51, 10.0, 0.1)])
    d.scalars["/nodes/plant/inputs/b1_z1/tau/accepted"] = _series(wall, rate * wall)
    r = _evaluate("nan-tau", d)
    (c,) = r["counts"]
    assert c["valid_used"] == pytest.approx(1.0) and r["pass"], r["failures"]
    t_from, t_to = FAULT_S - fb.COUNT_LEAD_S, FAULT_S + fb.WINDOW_S + 1.0
    taken = d.scalars["/nodes/plant/inputs/b1_z1/tau/accepted"]
    published = d.scalars["/nodes/wbc/outputs/b1_z1/tau/published"]
    assert (fb.value_at(taken, t_to) - fb.value_at(taken, t_from)) \
        / (fb.value_at(published, t_to) - fb.value_at(published, t_from)) < fb.VALID_USED_MIN


def test_valid_messages_pushed_out_unread_are_not_counted_as_junk():
    """A stalled receiver pushed out 40 samples unread: 30 junk, 10 valid (published - taken)."""
    d = _data()
    _junk_on_tau(d, 3000, 2970, 4000, 4000)
    _counter(d, "/nodes/plant/inputs/b1_z1/tau/accepted", _ramp(4000, 0.0, 10.0) - _ramp(10))
    _counter(d, "/nodes/plant/inputs/b1_z1/tau/dropped_unread", _ramp(40))
    r = _evaluate("nan-tau", d)
    (c,) = r["counts"]
    assert (c["injected"], c["counted"], c["valid_unread"]) == (3000, 3000, 10) and r["pass"], r["failures"]
    _counter(d, "/nodes/plant/inputs/b1_z1/tau/dropped_unread", _ramp(35))   # 5 junk neither refused nor unread
    r = _evaluate("nan-tau", d)
    assert not r["pass"] and "injected 3000 (junk), counted 2995" in r["failures"][0], r["failures"]
