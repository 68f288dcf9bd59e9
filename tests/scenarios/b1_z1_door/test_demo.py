"""`robot-stack demo` (demo.py): the door's multi-task MPC as four processes in real time, its
summary lines and the command's process sets."""

import pytest


def test_demo_summary_names_the_tracking_and_the_verdict():
    from robot_stack.scenarios.b1_z1_door.demo import format_summary

    s = {"controller": "multitask", "task": "door_friction_2p5kg", "duration_s": 5.0,
         "pids": {"plant": 1, "estimator": 2, "mpc": 3, "wbc": 4}, "final_angle_deg": 25.7,
         "desired_final_angle_deg": 25.8, "tracking_rmse_deg": 0.21, "max_angle_deg": 25.9,
         "base_height_error_max": 0.002, "fell": False, "k_final": [0.5, -1.25],
         "rate_hz": {"mpc": 69.9}, "compute_ms_p99": {"mpc": 9.5}, "deadline_miss_fraction": {"mpc": 0.002},
         "budgets_met": False, "missed_checks": ["mpc: deadline_miss_fraction <= max (0.006 vs 0.005)"],
         "recording": "demo.rrd", "plots": ["a.png"]}
    text = format_summary(s)
    assert "4 processes" in text and "final 25.7 deg (desired 25.8)" in text and "RMSE 0.21 deg" in text
    assert "budgets met: False (mpc: deadline_miss_fraction" in text and "mpc 69.9 Hz" in text


def test_demo_command_offers_the_door_and_the_cartpole_sets():
    import argparse

    from robot_stack import demo_command

    p = argparse.ArgumentParser()
    demo_command.add_arguments(p)
    assert p.parse_args([]).process_set == "door"
    assert p.parse_args(["--process-set", "cartpole"]).process_set == "cartpole"
    with pytest.raises(SystemExit):
        p.parse_args(["--process-set", "ballbot"])


@pytest.mark.slow
def test_door_demo_runs_four_processes_and_reports(tmp_path, capsys):
    """The demo end to end, 2 s (needs the multi-task model: trained on first use). Nothing
    here depends on timing: a busy machine may miss a budget (exit code 1)."""
    from robot_stack.scenarios.b1_z1_door.demo import run_door_demo

    code = run_door_demo(2.0, str(tmp_path / "demo.rrd"))
    out = capsys.readouterr().out
    assert code in (0, 1) and (tmp_path / "demo.rrd").is_file()
    assert "door demo: multitask MPC" in out and "4 processes" in out and "budgets met:" in out
