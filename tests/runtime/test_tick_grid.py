"""Ticks floored onto a grid: a 400 Hz node phase-locked to a 1 kHz plant."""

import dataclasses

import pytest

from robot_stack.config import ConfigError, repo_configs_dir
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.lockstep import schedule


def demo_spec(*overrides):
    return load_launch_config(repo_configs_dir() / "launch" / "demo.toml", overrides)


def test_grid_ticks_keep_the_rate_and_the_phase():
    spec = demo_spec("nodes.controller.offset_s=0.0005", "nodes.controller.tick_grid_s=0.001")
    ns = spec.node("controller")
    times_ms = [ns.tick_ns(k) / 1e6 for k in range(6)]
    assert times_ms == pytest.approx([0.5, 2.5, 5.5, 7.5, 10.5, 12.5])
    # every tick is the same phase after a plant tick
    assert all(abs((t - 0.5) % 1.0) < 1e-9 for t in times_ms)
    # 400 ticks per second, as without the grid
    idx = [n.name for n in spec.nodes].index("controller")
    ticks = [t for t, i in schedule(spec, 1.0) if i == idx]
    assert len(ticks) == 400
    plain = dataclasses.replace(ns, tick_grid_s=0.0)
    assert plain.tick_ns(1) == 500_000 + 2_500_000


def test_grid_longer_than_the_period_is_refused():
    with pytest.raises(ConfigError, match="tick_grid_s"):
        demo_spec("nodes.controller.tick_grid_s=0.01")
