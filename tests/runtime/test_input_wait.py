"""Waiting for a fresh input at a real-time tick (inputs.PORT.wait_s / wait_age_s)."""

import math
import threading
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
    """A callback subscription: `deliver()` (from another thread) stores a sample stamped now and
    notifies the condition, as ArrivalStampedInput's Zenoh callback does."""

    dropped = 0

    def __init__(self, arrived: threading.Condition) -> None:
        self.arrived, self.item, self.takes = arrived, None, 0

    def deliver(self) -> None:
        with self.arrived:
            self.item = (time.monotonic(), math.nan)
            self.arrived.notify_all()

    def take(self):
        self.takes += 1
        with self.arrived:
            item, self.item = self.item, None
        return [] if item is None else [item]

    def has_new(self) -> bool:
        return self.item is not None


def _wait_for_a_delayed_sample(sub, arrived: threading.Condition, poll_s: float):
    """wait_for_fresh_inputs on port x (10 s bound) while a timer delivers a sample to `sub`
    after 50 ms; (runner, delivery times, wake, end of the wait)."""
    runner = _Runner()
    delivered = []
    timer = threading.Timer(0.05, lambda: (delivered.append(time.monotonic()), sub.deliver()))
    wake = time.monotonic()
    timer.start()
    wait_for_fresh_inputs([("x", 10.0, 0.5, poll_s)], [("x", sub)], runner, wake, arrived)
    done = time.monotonic()
    timer.join()
    return runner, delivered, wake, done


def test_the_wait_sleeps_until_a_fresh_sample_arrives_then_ends():
    arrived = threading.Condition()
    sub = _Sub(arrived)
    runner, delivered, wake, done = _wait_for_a_delayed_sample(sub, arrived, 0.0)
    assert delivered and done >= delivered[0]          # it did not end before the sample came
    assert done < wake + 5.0 and math.isfinite(runner.stamp)   # nor wait for its 10 s bound
    assert sub.takes <= 3                               # asleep meanwhile, not polling


def test_an_old_sample_does_not_end_the_wait_and_the_wait_is_bounded():
    arrived = threading.Condition()
    runner, sub = _Runner(), _Sub(arrived)
    runner.stamp = time.monotonic() - 1.0   # a sample 1 s old: older than wait_age_s
    wake = time.monotonic()
    wait_for_fresh_inputs([("x", 0.02, 0.5, 0.0)], [("x", sub)], runner, wake, arrived)
    assert time.monotonic() >= wake + 0.02 and runner.stamp < wake   # waited the whole bound, in vain


def test_a_sample_already_in_ends_the_wait_at_once():
    arrived = threading.Condition()
    runner, sub = _Runner(), _Sub(arrived)
    sub.deliver()                             # arrived before the tick, not yet taken
    wake = time.monotonic()
    wait_for_fresh_inputs([("x", 10.0, 0.5, 0.0)], [("x", sub)], runner, wake, arrived)
    assert time.monotonic() < wake + 1.0 and sub.takes == 1


def test_no_wait_configured_means_fresh_enough_returns_at_once():
    arrived = threading.Condition()
    runner, sub = _Runner(), _Sub(arrived)
    runner.stamp = time.monotonic()
    wait_for_fresh_inputs([("x", 10.0, 0.5, 0.0)], [("x", sub)], runner, time.monotonic(), arrived)
    assert sub.takes == 0


def test_a_late_tick_takes_the_sample_an_on_time_tick_would_take_and_waits_less():
    """Age and bound run from the schedule: a tick scheduled 0.3 s ago (woken late) takes a
    sample stamped 0.2 s after its schedule at once (0.5 s old now, fresh at the schedule),
    and a tick whose wait_s has passed since its schedule does not wait at all."""
    arrived = threading.Condition()
    runner, sub = _Runner(), _Sub(arrived)
    now = time.monotonic()
    scheduled = now - 0.3
    runner.stamp = scheduled - 0.2       # 0.5 s old now, 0.2 s old at the schedule
    wait_for_fresh_inputs([("x", 10.0, 0.25, 0.0)], [("x", sub)], runner, scheduled, arrived)
    assert time.monotonic() < now + 1.0 and sub.takes == 0
    runner.stamp = -math.inf             # nothing fresh, but the 0.1 s bound ended 0.2 s ago
    wait_for_fresh_inputs([("x", 0.1, 0.25, 0.0)], [("x", sub)], runner, scheduled, arrived)
    assert time.monotonic() < now + 1.0 and sub.takes == 0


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


class _PolledSub:
    """A polled subscription (PolledInput): no callback, no notification; the sample becomes
    visible to take() once `deliver()` ran."""

    dropped = 0

    def __init__(self) -> None:
        self.item, self.takes = None, 0

    def deliver(self) -> None:
        self.item = (time.monotonic(), time.monotonic())

    def take(self):
        self.takes += 1
        item, self.item = self.item, None
        return [] if item is None else [item]


def test_a_polled_wait_finds_the_sample_without_a_notification():
    arrived = threading.Condition()   # never notified
    sub = _PolledSub()
    runner, delivered, wake, done = _wait_for_a_delayed_sample(sub, arrived, 0.002)
    assert delivered and done >= delivered[0] and math.isfinite(runner.stamp)
    assert done < wake + 5.0            # found by a poll, not at the 10 s bound
    assert sub.takes >= 2               # it looked more than once


def test_a_polled_wait_is_bounded():
    arrived = threading.Condition()
    runner, sub = _Runner(), _PolledSub()
    wake = time.monotonic()
    wait_for_fresh_inputs([("x", 0.02, 0.5, 0.005)], [("x", sub)], runner, wake, arrived)
    assert time.monotonic() >= wake + 0.02 and not math.isfinite(runner.stamp)


def test_wait_poll_parses_and_must_be_shorter_than_the_wait():
    assert _spec(wait_s=0.001, wait_age_s=0.002).node("dst").inputs["count"].wait_poll_s == 0.0
    assert _spec(wait_s=0.001, wait_age_s=0.002, wait_poll_s=5e-5).node("dst").inputs["count"].wait_poll_s == 5e-5
    with pytest.raises(ConfigError, match="wait_poll_s"):
        _spec(wait_s=0.0005, wait_age_s=0.001, wait_poll_s=0.001)
