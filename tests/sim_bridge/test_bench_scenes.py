"""`bench scenes` runs and reports consistent figures (speed itself is not asserted)."""

import argparse
import json

from robot_stack.bench import scenes


def test_bench_scenes_json(capsys):
    parser = argparse.ArgumentParser()
    scenes.add_arguments(parser)
    assert scenes.run(parser.parse_args(["--steps", "20", "--reset-every", "10", "--scenes", "ballbot", "--json"])) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["benchmark"] == "scenes" and report["config"] == {"steps": 20, "reset_every": 10}
    assert "cpu" in report["machine"]
    (r,) = report["results"]
    assert r["scene"] == "ballbot" and r["nv"] == 12 and r["nu"] == 6
    for k in ("mj_step", "plant_step"):
        assert 0.0 < r[k]["median_us"] <= r[k]["p99_us"]
