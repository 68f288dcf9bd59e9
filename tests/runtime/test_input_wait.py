"""Waiting for a fresh input at a real-time tick (inputs.PORT.wait_s / wait_age_s)."""

import math
import time

import pytest

from robot_stack.config import ConfigError
from robot_stack.runtime.node_process import wait_for_fresh_inputs
from .launch_tables import spec_with_nodes


class _Runner:
    """The part of NodeRunner the wait uses: offer() and wall_age()."""

    def __init__(self) -> None:
        self.stamp = -math.inf

    def offer(self, port, payload, arrival) -> None:
        self.stamp = payload  # the payload stands for the source data's wall stamp

    def wall_age(self, port, now) -> float:
        return now - self.stamp


class _Sub:
    """Yields nothing for `empty` takes, then one sample stamped at the moment it is taken."""

    def __init__(self, empty: int) -> None:
        self.empty, self.takes = empty, 0

    def take(self):
        self.takes += 1
        return (time.monotonic(), math.nan) if self.takes == self.empty + 1 else None


def test_the_wait_ends_when_a_fresh_sample_arrives():
    runner, sub = _Runner(), _Sub(empty=3)
    wake = time.monotonic()
    wait_for_fresh_inputs([("x", 10.0, 0.5)], [("x", sub)], runner, wake)
    assert sub.takes == 4 and math.isfinite(runner.stamp)  # returned on the 4th take, long before 10 s


def test_an_old_sample_does_not_end_the_wait_and_the_wait_is_bounded():
    runner, sub = _Runner(), _Sub(empty=10**9)
    runner.stamp = time.monotonic() - 1.0   # a sample 1 s old: older than wait_age_s
    wake = time.monotonic()
    wait_for_fresh_inputs([("x", 0.002, 0.5)], [("x", sub)], runner, wake)
    # it waited the whole bound (an old sample does not end it), polling at least once (more on an idle machine)
    assert time.monotonic() >= wake + 0.002 and sub.takes >= 1


def test_no_wait_configured_means_fresh_enough_returns_at_once():
    runner, sub = _Runner(), _Sub(empty=10**9)
    runner.stamp = time.monotonic()
    wait_for_fresh_inputs([("x", 10.0, 0.5)], [("x", sub)], runner, time.monotonic())
    assert sub.takes == 0


def _spec(**inp):
    nodes = {
        "src": {"class": "robot_stack.runtime.fault_nodes:TickSource", "rate_hz": 100.0, "outputs": {"count": "a"}},
        "dst": {"class": "robot_stack.runtime.fault_nodes:RaiseAfter", "rate_hz": 100.0,
                "inputs": {"count": {"topic": "a", "max_age_s": 0.1, **inp}}},
    }
    return spec_with_nodes(nodes)


def test_wait_keys_parse_and_default_to_no_wait():
    assert _spec().node("dst").inputs["count"].wait_s == 0.0
    i = _spec(wait_s=0.001, wait_age_s=0.002).node("dst").inputs["count"]
    assert (i.wait_s, i.wait_age_s) == (0.001, 0.002)


@pytest.mark.parametrize("bad", [{"wait_s": 0.01}, {"wait_s": 0.001}, {"wait_s": -0.001, "wait_age_s": 0.001}])
def test_bad_wait_keys_name_the_key(bad):
    with pytest.raises(ConfigError, match="nodes.dst.inputs.count.wait"):
        _spec(**bad)
