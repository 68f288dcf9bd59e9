"""Fault injection on the publishing side of a topic ([faults.TOPIC] of the launch config).

`wrap_publishers(spec, node, pubs, counters)` replaces the publisher of every output topic of
`node` that has an active fault table by a `FaultyPublisher`; the others stay Zenoh's own
publishers, so a topic without faults has no extra object or call in its publish path.

A FaultyPublisher's `put(payload)` (the control thread, once per message), inside its window
[t0 + start_s, t0 + stop_s) of the set's monotonic clock:

- loss: the message is not sent (`dropped`);
- delay_fraction / delay_ms: it is handed to a timer thread that sends it delay_ms later
  (`delayed`, counted when sent: one still waiting at `close` is neither sent nor counted);
- reorder: it is held back and sent right after the next message (`reordered`, counted when
  sent), also when that next message comes after the window: every one counted was overtaken;
- duplicate: it is sent twice (`duplicated`);

and, with `corrupt` set, a thread sends junk at corrupt_rate_hz (`corrupted`), built once from
each newest valid message (a flood thread that decoded and encoded a large plan at 1 kHz held
the MPC process's GIL long enough to delay its ticks): every value NaN or inf (header, seq and stamps kept), the payload cut
short by 8 bytes (`malformed`), or its schema version + 1 (`wrong_version`). The junk goes
through a blocking twin of the topic's publisher (zenoh_transport.blocking_twin: the same key
at the BACKGROUND priority, unless the transport is low-latency): the data publishers drop a
message when the link's queue is full, which a receiving process that stalls for tens of ms
causes for large messages (a 20 kB plan at 1 kHz lost tens of junk messages per stall), so
junk counted as sent never reached a receiver to be refused; blocking, the flood thread
waits instead, in a queue of its own (valid messages are not held behind it). Every message
handed to put inside the window is counted in `sent`. The random draws come from one
numpy Generator per topic seeded with (launch seed, topic, [faults.TOPIC] seed): the same
messages of a run are lost, delayed, reordered and duplicated every time, in every mode.
The counters are the node's telemetry counters fault/TOPIC/{sent, dropped, delayed,
reordered, duplicated, corrupted}; the recording has them per batch under
/nodes/NODE/faults/TOPIC/<counter>.

The threads are started from the control thread (they inherit its SCHED_FIFO priority), the
flood thread by `start(t0)`, the timer thread at the first delayed message.
"""

from __future__ import annotations

import heapq
import math
import struct
import threading
import time
import zlib

import numpy as np

from robot_stack.runtime.launch_config import FaultSpec, LaunchSpec, NodeSpec
from robot_stack.runtime.messages import Schema, decode, encode
from robot_stack.runtime.zenoh_transport import blocking_twin

COUNTERS = ("sent", "dropped", "delayed", "reordered", "duplicated", "corrupted")
_VERSION_OFFSET = 6    # the schema version's u16 in the message header (messages.py)


def fault_seed(launch_seed: int, topic: str, seed: int) -> list[int]:
    return [int(launch_seed), zlib.crc32(topic.encode()), int(seed)]


def junk(kind: str, schema: Schema, last: bytes | None) -> bytes:
    """One corrupt message of `kind` from the newest valid payload `last` (None: none yet)."""
    if kind == "malformed":
        return bytes(last[:-8]) if last is not None and len(last) > 8 else b"RSMG-junk"
    if last is None:
        return b"RSMG-junk" if kind == "malformed" else b""
    if kind == "wrong_version":
        out = bytearray(last)
        struct.pack_into("<H", out, _VERSION_OFFSET, (schema.version % 65535) + 1)
        return bytes(out)
    value = math.nan if kind == "nan" else math.inf
    msg = decode(schema, last)
    return bytes(encode(schema, msg.seq, msg.stamp_s, msg.wall_stamp_s,
                        {k: np.full(np.shape(v), value) for k, v in msg.data.items()}, check=False))


class FaultyPublisher:
    """A publisher's stand-in that injects one topic's faults (see the module docstring)."""

    def __init__(self, pub, fault: FaultSpec, schema: Schema, launch_seed: int, counters: dict[str, float],
                 junk_pub=None) -> None:
        self._pub = pub
        self._junk_pub = pub if junk_pub is None else junk_pub   # the flood's (blocking) publisher
        self.fault = fault
        self.schema = schema
        self._rng = np.random.default_rng(fault_seed(launch_seed, fault.topic, fault.seed))
        self._keys = {c: f"fault/{fault.topic}/{c}" for c in COUNTERS}
        self.counters = counters
        for k in self._keys.values():
            counters[k] = 0
        self._t_start = math.inf        # monotonic window, set by start(t0)
        self._t_stop = math.inf
        self._held: bytes | None = None  # a message held back (reorder)
        self._last: bytes | None = None  # the newest valid payload (junk is made from it)
        self._timer: threading.Thread | None = None
        self._due: list[tuple[float, int, bytes]] = []
        self._due_cv = threading.Condition()
        self._n_due = 0
        self._closed = False
        self._flood: threading.Thread | None = None

    def _count(self, what: str, n: int = 1) -> None:
        self.counters[self._keys[what]] += n

    def start(self, t0: float) -> None:
        """The set's t0 (monotonic): the window begins at t0 + start_s; the junk flood thread starts."""
        self._t_start = t0 + self.fault.start_s
        self._t_stop = t0 + self.fault.stop_s
        if self.fault.corrupt != "none" and self._flood is None:
            self._flood = threading.Thread(target=self._flood_loop, name=f"fault-flood-{self.fault.topic}",
                                           daemon=True)
            self._flood.start()

    def put(self, payload) -> None:
        self._last = payload
        now = time.monotonic()
        if not self._t_start <= now < self._t_stop:
            self._pub.put(payload)
            self._release_held()     # a message held at the window's end is still overtaken
            return
        f = self.fault
        self._count("sent")
        loss, delay, reorder, dup = self._rng.random(4)
        if loss < f.loss:
            self._count("dropped")
            return
        if delay < f.delay_fraction:
            self._later(now + f.delay_ms * 1e-3, payload)
            return
        if reorder < f.reorder and self._held is None:
            self._held = bytes(payload)
            return
        self._pub.put(payload)
        self._release_held()
        if dup < f.duplicate:
            self._count("duplicated")
            self._pub.put(payload)

    def _release_held(self) -> None:
        """Send the held message (after a newer one) and count it `reordered`."""
        if self._held is not None:
            held, self._held = self._held, None
            self._pub.put(held)
            self._count("reordered")

    # -- delays -----------------------------------------------------------------------------
    def _later(self, due: float, payload) -> None:
        """Send `payload` at monotonic time `due` [s] from the timer thread (counted `delayed` then)."""
        with self._due_cv:
            self._n_due += 1
            heapq.heappush(self._due, (due, self._n_due, bytes(payload)))
            self._due_cv.notify()
        if self._timer is None:
            self._timer = threading.Thread(target=self._timer_loop, name=f"fault-delay-{self.fault.topic}",
                                           daemon=True)
            self._timer.start()

    def _timer_loop(self) -> None:
        while not self._closed:
            with self._due_cv:
                while not self._due and not self._closed:
                    self._due_cv.wait(0.1)
                if self._closed:
                    return
                due, _, payload = self._due[0]
                left = due - time.monotonic()
                if left > 0:
                    self._due_cv.wait(left)
                    continue
                heapq.heappop(self._due)
            self._pub.put(payload)
            self._count("delayed")

    # -- junk -------------------------------------------------------------------------------
    def _flood_loop(self) -> None:
        period = 1.0 / self.fault.corrupt_rate_hz
        kind = self.fault.corrupt
        while not self._closed and time.monotonic() < self._t_start:
            time.sleep(min(0.01, max(0.0, self._t_start - time.monotonic())))
        k = 0
        begin = time.monotonic()
        source, msg = None, b""
        while not self._closed:
            now = time.monotonic()
            if now >= self._t_stop:
                return
            last = self._last
            if last is not source or not msg:   # made once per valid message, not per junk message
                source, msg = last, junk(kind, self.schema, last)
            if msg:
                self._junk_pub.put(msg)   # blocks while the link is full: each one counted is delivered
                self._count("corrupted")
            k += 1
            left = begin + k * period - time.monotonic()
            if left > 0:
                time.sleep(left)
            elif left < -0.1:           # far behind (a stalled process): no burst to catch up
                begin, k = time.monotonic(), 0

    def close(self) -> None:
        """Stop the threads (delayed messages not yet due are not sent)."""
        self._closed = True
        with self._due_cv:
            self._due_cv.notify_all()

    def __getattr__(self, name):   # anything else of the publisher (undeclare, key_expr, ...)
        return getattr(self._pub, name)


def wrap_publishers(spec: LaunchSpec, node: NodeSpec, schemas: dict[str, Schema], pubs: dict,
                    counters: dict[str, float]) -> dict:
    """`pubs` (topic -> publisher) with every topic of `node` that has an active [faults.TOPIC]
    behind a FaultyPublisher; `schemas`: topic -> its message schema."""
    out = dict(pubs)
    for topic in pubs:
        fault = spec.faults.get(topic)
        if fault is not None and fault.active:
            junk_pub = blocking_twin(pubs[topic]) if fault.corrupt != "none" and not spec.lowlatency else None
            out[topic] = FaultyPublisher(pubs[topic], fault, schemas[topic], spec.seed, counters, junk_pub)
    return out
