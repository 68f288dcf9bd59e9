"""One node as an OS process: `python -m robot_stack.runtime.node_process RUN_JSON NODE [NODE ...]`.

Started by the launcher. Opens a Zenoh session, declares its liveliness token once its
node is built and its ports are declared (that is its "ready"), waits for `ctl/start`,
then runs either the real-time loop (its own rate on the wall clock, inputs read as
latest values with `RingChannel(1)` + `try_recv` at the top of each tick; an input with
`record_arrival` is taken by a callback instead, which stamps its arrival time) or, in
distributed lockstep, one tick per `ctl/tick/<node>` command. The control loop itself
publishes the heartbeat, so a hung loop goes silent even if Zenoh's threads live on.
`ctl/failed` (a node the launcher declared failed) makes the real-time loop drop the last
messages of that node's topics, so the node takes its fallback at its next tick.
SIGTERM/SIGINT or `ctl/stop` end the loop; the final telemetry batch and counters are
sent and the session closed before exit. The process dies with its launcher
(PR_SET_PDEATHSIG).

Nodes that share a `process` in the launch config run in one such process: one Zenoh session
(its threads once, a message between them delivered inside the process), one control thread
per node at the node's own priority, on the process's CPUs. They live and die together: a
node that raises ends its own loop, and the launcher's failure policy decides for the rest.

Exit codes: 0 clean stop, 2 node could not be built, 3 node raised, 4 lockstep protocol error.
"""

from __future__ import annotations

import ctypes
import faulthandler
import gc
import json
import os
import queue
import signal
import math
import sys
import threading
import time
import traceback
from typing import Callable

from robot_stack.config import Config
from robot_stack.runtime.launch_config import InputSpec, LaunchSpec, NodeSpec
from robot_stack.runtime.node import build_node, load_node_class
from robot_stack.runtime.node_runner import NodeRunner
from robot_stack.runtime.realtime_clock import set_affinity, set_realtime_policy, sleep_until
from robot_stack.runtime.zenoh_transport import Keys, data_publisher, run_security, session_config, telemetry_publisher

EXIT_OK, EXIT_BUILD, EXIT_RAISED, EXIT_PROTOCOL = 0, 2, 3, 4
HEARTBEAT_MARGIN_S = 0.0005   # a beat between ticks only if it is due this long before the next tick
_PR_SET_PDEATHSIG = 1
LOCKSTEP_INPUT_TIMEOUT_S = 5.0
TELEMETRY_MESSAGE_BYTES = 2048
TELEMETRY_HEADER_SLACK_BYTES = 256  # counters grow a few digits during a run


class _Stop:
    requested = False


def low_latency_transport(spec: LaunchSpec, mode: str) -> bool:
    """Whether this run's sessions use Zenoh's low-latency transport: `[transport] lowlatency`
    in real time only. It has lost messages (large ones at 1 kHz in `bench latency`, and the
    first tick command of a distributed-lockstep run in 1 of ~14 test runs), which a real-time
    data plane survives (the newest value wins; inspect flags lost telemetry) but lockstep's
    tick protocol, which waits for every reply, does not."""
    return spec.lowlatency and mode == "realtime"


def stack_dump_path(run_json: str | os.PathLike, node: str) -> str:
    """Where a node process writes its stacks on SIGUSR1: beside the run's run.json."""
    return os.path.join(os.path.dirname(os.fspath(run_json)), f"{node}.stack")


def _die_with_parent(parent_pid: int) -> None:
    """SIGKILL this process when its launcher dies: with no launcher, no one records what a node
    would flush, and SIGKILL (unlike SIGTERM) also ends a node that is stopped (SIGSTOP)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:
        pass
    if os.getppid() != parent_pid:
        sys.exit(EXIT_OK)


def main(argv: list[str]) -> int:
    """argv: RUN_JSON NODE [NODE ...]: the nodes of one process (launch config `process`)."""
    run_json, names = argv[0], list(argv[1:])
    with open(run_json, encoding="utf-8") as f:
        run = json.load(f)
    _die_with_parent(int(run["launcher_pid"]))
    stop = _Stop()

    def on_signal(signum, frame):
        stop.requested = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    import zenoh

    spec = LaunchSpec.from_dict(run["spec"])
    first = spec.node(names[0])
    process = first.process or first.name
    # SIGUSR1 (from the launcher, when it declares this process hung) writes every thread's
    # Python stack to <run dir>/<node>.stack (one file, linked under each node's name), from
    # the signal handler itself: it works while a control loop spins or holds the GIL.
    stack_path = stack_dump_path(run_json, names[0])
    stack_file = open(stack_path, "w", encoding="utf-8")
    for other in names[1:]:
        os.link(stack_path, stack_dump_path(run_json, other))
    faulthandler.register(signal.SIGUSR1, file=stack_file, all_threads=True)
    keys = Keys(spec.prefix, run["run_id"])
    affinity_warning = set_affinity(first.cpus)  # before the session opens: Zenoh's threads inherit it
    realtime = run["mode"] == "realtime"
    # Zenoh's threads inherit SCHED_FIFO at the base priority, or the nodes' transport_priority
    # (so a busy machine cannot delay delivery); each control thread is set to its own once
    # its loop starts.
    warning = set_realtime_policy(spec.realtime_policy, max(transport_priority(spec, n) for n in names)) \
        if realtime else None
    endpoints = run["endpoints"]
    session = zenoh.open(session_config([endpoints[process]], endpoints["_connect"][process], spec.zenoh_config,
                                        low_latency_transport(spec, run["mode"]), run_security(spec, keys)))
    hosts: list[NodeHost] = []
    try:
        for name in names:
            host = NodeHost(spec, name, session, keys, realtime, stop)
            hosts.append(host)
            if not host.build():
                return EXIT_BUILD
            host.runner.set_display(float(run.get("display_rate_hz", 0.0)))   # the recording's 3D scene
        if len(hosts) == 1:
            return hosts[0].serve(run["mode"], [warning, affinity_warning], collect_on_start=True)
        # Several nodes: one control thread each (its own priority); the process's garbage is
        # collected and frozen once here, before any loop runs.
        gc.collect()
        gc.freeze()
        codes: dict[str, int] = {}
        threads = [threading.Thread(target=lambda h=h: codes.__setitem__(h.name, h.serve(
                       run["mode"], [warning, affinity_warning] if h is hosts[0] else [], collect_on_start=False)),
                   name=f"node-{h.name}") for h in hosts]
        for t in threads:
            t.start()
        for t in threads:
            while t.is_alive():
                t.join(timeout=0.1)   # a signal reaches the main thread only between joins
        return next((c for c in (codes.get(h.name, EXIT_PROTOCOL) for h in hosts) if c != EXIT_OK), EXIT_OK)
    finally:
        for host in hosts:
            host.close()
        session.close()


class NodeHost:
    """One node inside a node process: its object, runner, ports, control queue and token."""

    def __init__(self, spec: LaunchSpec, name: str, session, keys: Keys, realtime: bool, stop: _Stop) -> None:
        import zenoh

        self.spec, self.name, self.session, self.keys, self.realtime, self.stop = spec, name, session, keys, realtime, stop
        self.ns = spec.node(name)
        self.ev_pub = session.declare_publisher(keys.event(name), congestion_control=zenoh.CongestionControl.BLOCK)
        self.runner: NodeRunner | None = None
        self.token = None
        self.code = EXIT_OK

    def event(self, level: str, text: str, **extra) -> None:
        self.ev_pub.put(json.dumps({"node": self.name, "level": level, "text": text, "wall": time.monotonic(),
                                    **extra}))

    def build(self) -> bool:
        """Build the node and declare its ports and liveliness token (its "ready"); False (an
        ERROR event sent) if the node cannot be built."""
        import zenoh

        spec, ns, session, keys, name = self.spec, self.ns, self.session, self.keys, self.name
        try:
            cls = load_node_class(ns.class_path)
            node = build_node(cls, Config.from_dict(ns.params, source=f"{spec.source} [nodes.{name}.params]"),
                              ns.seed, ns.rate_hz)
        except Exception:
            self.event("ERROR", f"node {name} could not be built:\n{traceback.format_exc()}")
            self.code = EXIT_BUILD
            return False
        runner = self.runner = NodeRunner(ns, node, 1)
        runner.set_telemetry_capacity(telemetry_rows_per_message(runner))
        self.pubs = {topic: data_publisher(session, keys.data(topic), spec.data_plane)
                     for topic in set(ns.outputs.values())}
        self.injectors = []
        if any(spec.faults.get(topic) is not None and spec.faults[topic].active for topic in self.pubs):
            from robot_stack.runtime.fault_injection import FaultyPublisher, wrap_publishers

            schemas = {topic: cls.OUTPUTS[port] for port, topic in ns.outputs.items()}
            self.pubs = wrap_publishers(spec, ns, schemas, self.pubs, runner.counters)
            self.injectors = [p for p in self.pubs.values() if isinstance(p, FaultyPublisher)]
        # Inputs a real-time tick may wait for, or whose arrival is recorded, are taken by a
        # callback that stamps the arrival and wakes a waiting tick (`arrived`).
        self.arrived = threading.Condition()
        self.subs = [(port, subscription(session, keys.data(inp.topic), inp, self.realtime, self.arrived))
                     for port, inp in ns.inputs.items()]
        self.hb_pub = session.declare_publisher(keys.heartbeat(name))
        self.tel_pub = telemetry_publisher(session, keys.telemetry(name))
        ctl = self.ctl = queue.SimpleQueue()
        self.ctl_subs = [session.declare_subscriber(keys.ctl(k), lambda s, k=k: ctl.put((k, s.payload.to_bytes())))
                         for k in ("start", "stop", "failed", f"tick/{name}")]
        self.done_pub = session.declare_publisher(keys.ctl(f"done/{name}"),
                                                  congestion_control=zenoh.CongestionControl.BLOCK)
        self.token = session.liveliness().declare_token(keys.alive(name))
        return True

    def ship(self, batch) -> None:
        if batch is not None:
            self.tel_pub.put(batch.to_bytes())
        for level, text in self.runner.drain_events():
            self.event(level, text)

    def serve(self, mode: str, warnings: list[str | None], collect_on_start: bool) -> int:
        """Wait for the start command (heart beating), then run the node's loop; the exit code."""
        spec, ns, stop, ctl = self.spec, self.ns, self.stop, self.ctl
        try:
            t0 = None
            resume = False
            while t0 is None and not stop.requested:
                try:
                    kind, payload = ctl.get(timeout=spec.heartbeat_period_s)
                except queue.Empty:
                    self.hb_pub.put(b"")
                    continue
                if kind == "start":
                    start = json.loads(payload)
                    t0, resume = float(start["t0"]), bool(start.get("resume", False))
                elif kind == "stop":
                    stop.requested = True
            if stop.requested:
                return EXIT_OK
            warnings = list(warnings)
            if self.realtime:
                warnings.append(set_realtime_policy(spec.realtime_policy, ns_priority(spec, self.name)))
            for injector in self.injectors:   # after the policy: its threads inherit the control thread's
                injector.start(t0)
            for w in dict.fromkeys(w for w in warnings if w):
                self.event("WARN", w)
            self.event("INFO", f"node {self.name} started", pid=os.getpid())
            if collect_on_start:
                # A full collection over everything imported so far takes tens of ms: do it now,
                # then exclude those objects from every later collection (the loop's garbage is young).
                gc.collect()
                gc.freeze()
            if mode == "realtime":
                self.code = realtime_loop(spec, ns, self.runner, self.subs, self.pubs, self.hb_pub, self.ship, ctl,
                                          stop, t0, self.arrived, resume)
            else:
                self.code = lockstep_loop(spec, ns, self.runner, self.subs, self.pubs, self.hb_pub, self.done_pub,
                                          self.ship, ctl, stop)
        except Exception:
            self.event("ERROR", f"node process {self.name} failed:\n{traceback.format_exc()}")
            self.code = EXIT_PROTOCOL
        return self.code

    def close(self) -> None:
        """Send the final telemetry, counters and exit code; close the node; drop the token."""
        runner = self.runner
        for injector in getattr(self, "injectors", []):
            injector.close()
        if runner is not None:
            try:
                batch = runner.take_batch()
                if batch is not None:
                    self.tel_pub.put(batch.to_bytes())
                for level, text in runner.drain_events():
                    self.event(level, text)
                self.event("SUMMARY", f"node {self.name} exits with code {self.code}", counters=runner.counters,
                           exit_code=self.code, pid=os.getpid())
            except Exception:
                pass
            close = getattr(runner.node, "close", None)
            if callable(close):
                close()
        if self.token is not None:
            self.token.undeclare()


def subscription(session, key: str, inp: InputSpec, realtime: bool, arrived: threading.Condition):
    """The input's subscription: a callback that stamps arrivals and wakes a waiting tick
    (ArrivalStampedInput) for inputs a real-time tick waits for or whose arrival is recorded,
    unless the wait polls (PolledInput); else the newest sample, read at the tick (LatestInput)."""
    if realtime and inp.wait_s > 0 and inp.wait_poll_s > 0:
        return PolledInput(session, key)
    if realtime and (inp.record_arrival or inp.wait_s > 0):
        return ArrivalStampedInput(session, key, arrived)
    return LatestInput(session, key)


INPUT_DEPTH = 256  # samples an input keeps between two ticks (the oldest go first when more arrive)


class LatestInput:
    """The samples of a subscription since the last take (a RingChannel(INPUT_DEPTH)), read by
    the control loop when it ticks. Every one is handed to the runner, oldest first, which keeps
    the newest good one: a flood of bad messages does not push a good one out unread."""

    def __init__(self, session, key: str) -> None:
        import zenoh

        self._sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(INPUT_DEPTH))
        self.dropped = 0   # samples pushed out unread (not known for a RingChannel: 0)

    def take(self) -> list[tuple[bytes, float]]:
        """(payload, arrival time) of every unread sample, oldest first, arrival NaN (unknown)."""
        out = []
        while (sample := self._sub.try_recv()) is not None:
            out.append((sample.payload.to_bytes(), math.nan))
        return out


class PolledInput(LatestInput):
    """LatestInput whose take stamps the samples with the time they were taken (time.monotonic):
    a waiting tick polls it (inputs.PORT.wait_poll_s), so that no Python runs on Zenoh's
    receiving thread; the arrival errs late by up to the poll interval."""

    def take(self) -> list[tuple[bytes, float]]:
        out = []
        while (sample := self._sub.try_recv()) is not None:
            out.append((sample.payload.to_bytes(), time.monotonic()))
        return out


class ArrivalStampedInput:
    """The samples of a subscription since the last take, each with its arrival time
    (time.monotonic), taken by a callback on Zenoh's receiving thread (it needs the GIL there: a
    few us per message, delayed while the control loop holds the GIL, so the recorded arrival
    errs late, never early). Each arrival notifies `arrived`, on which a tick waiting for fresh
    inputs sleeps. At most INPUT_DEPTH are kept; older ones are pushed out unread (`dropped`)."""

    def __init__(self, session, key: str, arrived: threading.Condition) -> None:
        import zenoh

        self._arrived = arrived
        self._items: list[tuple[bytes, float]] = []
        self.dropped = 0
        self._sub = session.declare_subscriber(key, zenoh.handlers.Callback(self._put, indirect=False))

    def _put(self, sample) -> None:
        now = time.monotonic()
        item = (sample.payload.to_bytes(), now)
        with self._arrived:
            items = self._items
            if len(items) >= INPUT_DEPTH:
                del items[0]
                self.dropped += 1
            items.append(item)
            self._arrived.notify_all()

    def take(self) -> list[tuple[bytes, float]]:
        with self._arrived:
            items, self._items = self._items, []
        return items

    def has_new(self) -> bool:
        """Whether a sample arrived since the last take (call with `arrived` held)."""
        return bool(self._items)


def telemetry_rows_per_message(runner: NodeRunner) -> int:
    """Rows per telemetry message so that it stays under TELEMETRY_MESSAGE_BYTES.

    With zenoh 1.10 a put of a few kB or more can block the calling thread for 5-50 ms,
    while puts of 3 kB or less take tens of microseconds (above 3 kB Zenoh's default config
    uses its shared-memory pool, which zenoh_transport turns off; docs/platform-notes.md).
    """
    header = len(runner.take_batch_template().to_bytes()) + TELEMETRY_HEADER_SLACK_BYTES
    row = 8 * len(runner.telemetry.columns)
    return max(1, (TELEMETRY_MESSAGE_BYTES - header) // row)


def transport_priority(spec: LaunchSpec, name: str) -> int:
    """The SCHED_FIFO priority of the node's Zenoh threads: its `transport_priority`, else the base."""
    tp = spec.node(name).transport_priority
    return spec.realtime_priority if tp is None else tp


def ns_priority(spec: LaunchSpec, name: str) -> int:
    """The node's `priority` if set, else rate-monotonic: above the base (Zenoh's threads) by 1 + the rank of the rate."""
    if spec.node(name).priority is not None:
        return spec.node(name).priority
    rates = sorted({n.rate_hz for n in spec.nodes})
    return spec.realtime_priority + 1 + rates.index(spec.node(name).rate_hz)


def realtime_loop(spec: LaunchSpec, ns: NodeSpec, runner: NodeRunner, subs: list, pubs: dict, hb_pub,
                  ship: Callable, ctl: queue.SimpleQueue, stop: _Stop, t0: float,
                  arrived: threading.Condition, resume: bool = False) -> int:
    """Tick at the node's rate on the wall clock from t0 (time.monotonic) until stopped; with
    `resume` (a process the launcher started again in a running set) from its first tick after now."""
    period = ns.period_ns * 1e-9
    offset = ns.offset_ns * 1e-9

    def tick_time(k: int) -> float:  # seconds after t0 of tick k (see NodeSpec.tick_ns)
        return ns.tick_ns(k) * 1e-9

    spin = spec.spin_s
    waits = [(port, inp.wait_s, inp.wait_age_s, inp.wait_poll_s) for port, inp in ns.inputs.items() if inp.wait_s > 0]
    hb_period = spec.heartbeat_period_s
    tel_period = spec.telemetry_period_s
    k = 0
    prev_wake = None
    prev_cpu_end = math.nan   # the thread's CPU clock at the previous tick's end
    next_hb = 0.0
    next_ship = t0 + tel_period
    if resume:
        now = time.monotonic()
        k = max(0, int((now - t0 - offset) / period) - 1)
        while t0 + tick_time(k) < now:
            k += 1
        next_ship = now + tel_period
    while time.monotonic() < t0 + offset - hb_period and not stop.requested:  # beat until the start
        hb_pub.put(b"")
        time.sleep(hb_period / 2)
    while not stop.requested:
        scheduled = t0 + tick_time(k)
        # A heartbeat due well before the next tick is sent while waiting for it, so that a slow
        # node's beats are not one tick apart (nor after a stalled tick only).
        while next_hb < scheduled - HEARTBEAT_MARGIN_S and not stop.requested:
            time.sleep(max(0.0, next_hb - time.monotonic()))   # a beat needs no busy-wait precision
            hb_pub.put(b"")
            next_hb = time.monotonic() + hb_period
        sleep_until(scheduled, spin)
        wake = time.monotonic()
        late_start = False
        if wake - scheduled >= period:  # lost the CPU for more than a period: skip to the current tick
            k_now = k
            while t0 + tick_time(k_now + 1) <= wake:
                k_now += 1
            runner.counters["skipped_ticks"] += k_now - k
            k = k_now
            scheduled = t0 + tick_time(k)
            late_start = True
        take_inputs(subs, runner)
        if waits:
            wait_for_fresh_inputs(waits, subs, runner, scheduled, arrived)
        start, cpu_start = time.monotonic(), time.thread_time()
        stopping = False
        while not ctl.empty():
            kind, payload = ctl.get_nowait()
            if kind == "stop":
                stopping = True
            elif kind == "failed":   # the launcher declared a node failed: its last messages go
                runner.forget(json.loads(payload)["topics"])
        if stopping:
            break
        t = tick_time(k)
        try:
            published = runner.tick(t, wake - t0, wake)
            for topic, payload in published:
                pubs[topic].put(payload)
            runner.after_publish(t)
        except Exception:
            ship(runner.take_batch())
            return EXIT_RAISED
        end, cpu_end = time.monotonic(), time.thread_time()
        miss = late_start or end > t0 + tick_time(k + 1)
        batch = runner.record(t, wake - t0, end - start, period if prev_wake is None else wake - prev_wake,
                              wake - scheduled, miss, cpu_end - cpu_start, cpu_end - prev_cpu_end)
        prev_cpu_end = cpu_end
        if batch is not None or end >= next_ship or any(level == "ERROR" for level, _ in runner.events):
            ship(batch if batch is not None else runner.take_batch())
            next_ship = end + tel_period
        if end >= next_hb:
            hb_pub.put(b"")
            next_hb = end + hb_period
        prev_wake = wake
        k += 1
    return EXIT_OK


def take_inputs(subs: list, runner: NodeRunner) -> None:
    """Hand every unread sample of every subscription to the runner, oldest first (it keeps the
    newest good one), and the count of samples pushed out unread."""
    for port, sub in subs:
        for item in sub.take():
            runner.offer(port, *item)
        if sub.dropped:
            runner.counters[f"in/{runner.spec.inputs[port].topic}/dropped_unread"] = sub.dropped


def wait_for_fresh_inputs(waits: list[tuple[str, float, float, float]], subs: list, runner: NodeRunner,
                          scheduled: float, arrived: threading.Condition) -> None:
    """Until every (port, wait_s, wait_age_s, wait_poll_s) has a sample at most wait_age_s old
    at the tick's `scheduled` time (time.monotonic), or wait_s after it has passed: sleep on
    `arrived` (notified by the waited inputs' callbacks, so the tick starts as soon as its data
    is in, without spinning), or, while a polled input (wait_poll_s > 0) is pending, for its
    poll interval, and take what arrived. Both bounds are measured from the schedule, not from
    the wake-up: a tick that starts late takes the sample an on-time tick would have taken and
    waits less, so one late tick does not make the next wait for the next sample (a lag that
    would sustain itself)."""
    while True:
        now = time.monotonic()
        pending = [(scheduled + wait_s - now, poll_s) for port, wait_s, age_s, poll_s in waits
                   if now < scheduled + wait_s and runner.wall_age(port, scheduled) > age_s]
        if not pending:
            return
        timeout = max(left for left, _ in pending)
        polls = [poll_s for _, poll_s in pending if poll_s > 0]
        if polls:
            time.sleep(min(timeout, min(polls)))
        else:
            with arrived:
                if not any(sub.has_new() for _, sub in subs if hasattr(sub, "has_new")):
                    arrived.wait(timeout)
        take_inputs(subs, runner)


def lockstep_loop(spec: LaunchSpec, ns: NodeSpec, runner: NodeRunner, subs: list, pubs: dict, hb_pub, done_pub,
                  ship: Callable, ctl: queue.SimpleQueue, stop: _Stop) -> int:
    """One tick per `ctl/tick/<node>` command, after the inputs it expects (by seq) have arrived."""
    port_topic = {p: i.topic for p, i in ns.inputs.items()}
    wall0 = time.monotonic()
    last_t = None
    last_reply: tuple[int, str] | None = None   # (t_ns, reply) of the last tick run: a repeated command gets it again
    n_ticks = 0
    next_hb = 0.0
    while not stop.requested:
        if time.monotonic() >= next_hb:
            hb_pub.put(b"")
            next_hb = time.monotonic() + spec.heartbeat_period_s
        try:
            kind, payload = ctl.get(timeout=spec.heartbeat_period_s)
        except queue.Empty:
            continue
        if kind == "stop":
            break
        if kind != f"tick/{ns.name}":
            continue
        cmd = json.loads(payload)
        if last_reply is not None and cmd["t_ns"] <= last_reply[0]:
            if cmd["t_ns"] == last_reply[0]:   # the launcher repeated a command whose reply it missed
                done_pub.put(last_reply[1])
            continue
        t = cmd["t_ns"] * 1e-9
        expect = cmd["expect"]
        give_up = time.monotonic() + LOCKSTEP_INPUT_TIMEOUT_S
        for port, sub in subs:
            want = expect.get(port_topic[port], -1)
            while True:
                for item in sub.take():
                    runner.offer(port, *item)
                if runner.latest_seq(port) >= want:
                    break
                if time.monotonic() > give_up or stop.requested:
                    runner.events.append(("ERROR", f"lockstep: input {port} seq {want} never arrived"))
                    ship(runner.take_batch())
                    return EXIT_PROTOCOL
                time.sleep(2e-5)
        start = time.monotonic()
        try:
            published = runner.tick(t, t, start)
            for topic, data in published:
                pubs[topic].put(data)
            runner.after_publish(t)
        except Exception:
            ship(runner.take_batch())
            done_pub.put(json.dumps({"error": True}))
            return EXIT_RAISED
        end = time.monotonic()
        last_reply = (cmd["t_ns"], json.dumps({"t_ns": cmd["t_ns"], "published": runner.last_outputs_seq}))
        done_pub.put(last_reply[1])
        period = ns.period_ns * 1e-9 if last_t is None else t - last_t
        last_t = t
        batch = runner.record(t, start - wall0, end - start, period, 0.0, False)
        n_ticks += 1
        if batch is not None or runner.events or n_ticks % 256 == 0:
            ship(batch if batch is not None else runner.take_batch())
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
