"""The optional per-node SCHED_FIFO `priority` of a launch config (default: rate-monotonic) and
`transport_priority` of the node's Zenoh threads (default: the base)."""

import pytest

from robot_stack.config import ConfigError
from robot_stack.runtime.node_process import ns_priority, transport_priority
from .launch_tables import spec_with_nodes
from .process_set import DEMO


def _spec(priority=None, transport=None):
    nodes = {
        "fast": {"class": "robot_stack.runtime.fault_nodes:TickSource", "rate_hz": 1000.0, "outputs": {"count": "a"}},
        "slow": {"class": "robot_stack.runtime.fault_nodes:TickSource", "rate_hz": 70.0, "outputs": {"count": "b"}},
    }
    if priority is not None:
        nodes["slow"]["priority"] = priority
    if transport is not None:
        nodes["fast"]["transport_priority"] = transport
    return spec_with_nodes(nodes)


def test_default_is_rate_monotonic_above_the_base():
    spec = _spec()
    assert spec.node("slow").priority is None
    assert (ns_priority(spec, "slow"), ns_priority(spec, "fast")) == (51, 52)


def test_a_set_priority_wins_and_may_sit_below_the_base():
    spec = _spec(49)
    assert (ns_priority(spec, "slow"), ns_priority(spec, "fast")) == (49, 52)


@pytest.mark.parametrize("bad", [0, 100, 1.5, "high"])
def test_bad_priority_names_the_key(bad):
    with pytest.raises(ConfigError, match="nodes.slow.priority"):
        _spec(bad)


def test_the_watchdog_stays_below_every_node():
    from robot_stack.runtime.launcher import watchdog_priority

    assert watchdog_priority(_spec()) == 49         # below Zenoh's base 50
    assert watchdog_priority(_spec(49)) == 48       # below a node set under the base
    assert watchdog_priority(_spec(1)) == 1         # SCHED_FIFO's floor


def test_transport_priority_defaults_to_the_base_and_may_be_set():
    assert (transport_priority(_spec(), "fast"), transport_priority(_spec(), "slow")) == (50, 50)
    spec = _spec(transport=52)
    assert spec.node("fast").transport_priority == 52
    assert (transport_priority(spec, "fast"), transport_priority(spec, "slow")) == (52, 50)
    assert ns_priority(spec, "fast") == 52  # the control thread's own priority is unchanged


@pytest.mark.parametrize("bad", [0, 100, 2.5, "high"])
def test_bad_transport_priority_names_the_key(bad):
    with pytest.raises(ConfigError, match="nodes.fast.transport_priority"):
        _spec(transport=bad)


def test_the_watchdog_stays_below_every_transport_priority():
    from robot_stack.runtime.launcher import watchdog_priority

    assert watchdog_priority(_spec(transport=52)) == 49  # above the base: the base still rules
    assert watchdog_priority(_spec(transport=30)) == 29


def test_the_launcher_leaves_sched_fifo_before_it_waits_for_the_nodes_to_exit(monkeypatch):
    """A launcher polling waitpid at SCHED_FIFO starved a node's exiting thread of its core."""
    import os

    from robot_stack.runtime import launcher as launcher_module
    from robot_stack.runtime.launch_config import load_launch_config
    from robot_stack.runtime.realtime_clock import set_normal_policy, set_realtime_policy

    if set_realtime_policy("fifo", 1) is not None:
        pytest.skip("SCHED_FIFO not permitted here")
    set_normal_policy()
    seen = {"watching": set(), "stopping": set()}
    drain = launcher_module.ProcessSet._drain

    def recording_drain(self):
        if self.started:
            seen["stopping" if self.stopping else "watching"].add(os.sched_getscheduler(0))
        return drain(self)

    monkeypatch.setattr(launcher_module.ProcessSet, "_drain", recording_drain)
    spec = load_launch_config(DEMO)
    result = launcher_module.launch(spec, "realtime", 0.5, announce=lambda line: None)
    assert result.exit_code == 0
    assert seen["watching"] == {os.SCHED_FIFO}  # the watch loop ran at FIFO, so the check means something
    assert seen["stopping"] == {os.SCHED_OTHER}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
