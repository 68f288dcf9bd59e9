"""The tables every launch config needs besides [nodes], for tests that parse small configs in memory."""

from robot_stack.config import Config
from robot_stack.runtime.launch_config import LaunchSpec, parse_launch_config

BASE = {
    "launch": {"name": "t", "duration_s": 1.0},
    "health": {"heartbeat_period_s": 0.01, "heartbeat_timeout_s": 0.5, "startup_timeout_s": 10.0,
               "stop_timeout_s": 1.0},
    "timing": {"spin_s": 0.0, "realtime_policy": "other", "realtime_priority": 50, "telemetry_period_s": 0.1},
    "budgets": {"max_deadline_miss_fraction": 0.01},
}


def spec_with_nodes(nodes: dict) -> LaunchSpec:
    """The LaunchSpec of BASE plus these [nodes] tables."""
    return parse_launch_config(Config.from_dict({**BASE, "nodes": nodes}))
