"""The launcher: validates a launch spec, starts one process per node, watches them, records, stops them.

Health: a node is failed when its process exits, its liveliness token vanishes (a kill
is seen within milliseconds), its control loop's heartbeat is older than
`health.heartbeat_timeout_s` (a frozen or spinning process; real time only — in
distributed lockstep a tick unanswered for LOCKSTEP_TICK_TIMEOUT_S), or it reports an error.
Every failure is logged to the recording (/launch/events) with the time it was noticed.
Then, per the failed node's launch config (real time): while its `restart.max` is not used
up, its process is started again `restart.backoff_s` after the failure (a hung one is
killed first) and rejoins the running set at its next tick on the set's clock; otherwise its
`on_failure` (default `[health] on_failure`) decides: "stop" stops the set (`ctl/stop`, then
SIGTERM, then SIGKILL after `health.stop_timeout_s`), "continue" keeps the others running to
the end of the duration (the exit code still reports the failure). Dependent nodes see the
failed node's topics go stale and take their fallbacks meanwhile: at their next tick once the
launcher has noticed the failure (`ctl/failed` names the node's topics, and their runners drop
its last messages), before that once those are older than their `max_age_s`.
SIGINT/SIGTERM on the launcher stop the set the same way; the recording is completed in
every case.
"""

from __future__ import annotations

import gc
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.launch_config import LaunchSpec
from robot_stack.runtime.lockstep import attach_scenes, run_lockstep, schedule, write_header
from robot_stack.runtime.node import build_node, load_node_class
from robot_stack.runtime.node_process import low_latency_transport, stack_dump_path
from robot_stack.runtime.process_cpu import cpu_between, thread_cpu_ns
from robot_stack.runtime.realtime_clock import set_normal_policy, set_realtime_policy
from robot_stack.runtime.recording import Recorder
from robot_stack.runtime.telemetry import TelemetryBatch
from robot_stack.runtime.zenoh_transport import Keys, endpoint, free_tcp_ports, run_security, session_config

START_DELAY_S = 0.2        # the common t0 lies this far after the start command
MONITOR_PERIOD_S = 0.005   # the launcher's watch loop (a dead node is noticed within one period plus Zenoh's)
STACK_DUMP_WAIT_S = 0.05   # a hung node has this long after SIGUSR1 to write its stacks before SIGKILL
RECORD_FLUSH_PERIOD_S = 5.0   # lockstep runs: telemetry reaches the .rrd every 5 s (each flush costs ~1-2 ms a column)
LOCKSTEP_TICK_TIMEOUT_S = 10.0
LOCKSTEP_RESEND_S = 0.5    # a tick command without a reply is repeated this often (a lost first command)
EXIT_FAILED, EXIT_SIGINT, EXIT_SIGTERM = 1, 130, 143


@dataclass
class Failure:
    node: str
    reason: str
    noticed_monotonic: float


@dataclass
class RunResult:
    exit_code: int
    failure: Failure | None = None
    pids: dict[str, int] = field(default_factory=dict)
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    counters: dict[str, dict] = field(default_factory=dict)
    signal: int | None = None


def preflight(spec: LaunchSpec) -> None:
    """Build (then drop) every node in this process, so bad params fail before any process starts."""
    for ns in spec.nodes:
        try:
            node = build_node(load_node_class(ns.class_path),
                              Config.from_dict(ns.params, source=f"{spec.source} [nodes.{ns.name}.params]"),
                              ns.seed, ns.rate_hz)
        except ConfigError:
            raise
        except Exception as exc:
            raise ConfigError(f"{spec.source}: node '{ns.name}' ({ns.class_path}) could not be built from its "
                              f"params: {type(exc).__name__}: {exc}") from exc
        close = getattr(node, "close", None)
        if callable(close):
            close()


# Thread pools of the math libraries a node imports (numpy's OpenBLAS, OpenMP): in a node
# process they are started at import time, before the node pins itself to its CPUs and
# takes its SCHED_FIFO priority, so they inherit the launcher's (any CPU, below every node).
# A BLAS call that splits its work hands part of it to such a thread and waits for it: the
# control thread stalls while the worker waits behind another core's nodes (a 400 Hz WBC
# then loses about 1 ms in many of its ticks). Each node is one thread of
# compute by design, so the pools get one thread; a value the user set is kept.
MATH_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_math_env(env: dict[str, str]) -> dict[str, str]:
    """The MATH_THREAD_VARIABLES not set in `env`, each = "1"."""
    return {k: "1" for k in MATH_THREAD_VARIABLES if k not in env}


def watchdog_priority(spec: LaunchSpec) -> int:
    """SCHED_FIFO priority of the launcher's watch loop: one below Zenoh's base and below any
    node's own `priority` or `transport_priority` (its recording flushes take tens of ms; no
    node may wait for them)."""
    lowest = min([spec.realtime_priority] + [p for n in spec.nodes for p in (n.priority, n.transport_priority)
                                             if p is not None])
    return max(1, lowest - 1)


def launch(spec: LaunchSpec, mode: str, duration_s: float, record_path: str | None = None,
           *, announce: Callable[[str], None] = print) -> RunResult:
    """Run the set in `mode` for `duration_s` seconds; returns the exit code and what happened."""
    if mode != "realtime" and any(f.active for f in spec.faults.values()):
        raise ConfigError(f"{spec.source}: key 'faults': fault injection runs in real time only (mode {mode!r}: "
                          f"the lockstep tick protocol needs every message)")
    if mode == "lockstep":
        res = run_lockstep(spec, duration_s, record_path)
        return RunResult(res.exit_code, counters=res.counters)
    preflight(spec)
    return ProcessSet(spec, mode, record_path, announce).run(duration_s)


class ProcessSet:
    """One run of a launch spec as separate processes (real time or distributed lockstep)."""

    def __init__(self, spec: LaunchSpec, mode: str, record_path: str | None,
                 announce: Callable[[str], None]) -> None:
        self.spec = spec
        self.mode = mode
        self.record_path = record_path
        self.announce = announce
        self.run_id = uuid.uuid4().hex[:12]
        self.keys = Keys(spec.prefix, self.run_id)
        self.procs: dict[str, subprocess.Popen] = {}
        self.failure: Failure | None = None
        self.failed: set[str] = set()
        self.stop_requested = False
        self.last_drain = time.monotonic()
        self.signal: int | None = None
        self.last_hb: dict[str, float] = {}
        self.alive: set[str] = set()
        self.counters: dict[str, dict] = {}
        self.child_exit: dict[str, int | None] = {}
        self.recorder: Recorder | None = None
        self.t0 = 0.0
        self.started = False
        self.stopping = False
        self.restarts: dict[str, int] = {}             # OS process -> restarts so far
        self.pending_restart: dict[str, float] = {}    # OS process -> when (monotonic) to start it again
        self.restarting: dict[str, float] = {}         # OS process started again -> when; not yet rejoined

    # -- plumbing ----------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:
        self.signal = signum

    def _event(self, level: str, text: str) -> None:
        wall = time.monotonic() - self.t0 if self.t0 else 0.0
        if self.recorder:
            self.recorder.event("/launch/events", level, text, wall)
        self.announce(f"[launch] {level}: {text}")

    def _fail(self, node: str, reason: str) -> None:
        if node in self.failed or self.signal is not None:
            return
        now = time.monotonic()
        self.failed.add(node)
        if self.failure is None:
            self.failure = Failure(node, reason, now)
        pid = self.procs[node].pid if node in self.procs else 0
        ns = self.spec.node(node)
        proc = ns.process_name
        live = self.started and self.mode == "realtime" and not self.stop_requested and not self.stopping
        if live and (proc in self.pending_restart or self.restarts.get(proc, 0) < ns.restart_max):
            if proc not in self.pending_restart:
                self.restarts[proc] = self.restarts.get(proc, 0) + 1
                self.pending_restart[proc] = now + ns.restart_backoff_s
            then = (f"restarting its process in {ns.restart_backoff_s:g} s (restart {self.restarts[proc]} of "
                    f"{ns.restart_max}); the others continue on their fallbacks")
        else:
            keep_going = ns.on_failure == "continue" and self.started
            if not keep_going:
                self.stop_requested = True
            then = "the others continue on their fallbacks" if keep_going else "stopping the set"
        self._event("ERROR", f"node {node} (pid {pid}) failed: {reason}; noticed at monotonic {now:.6f}; " + then)
        if live and not self.stop_requested:
            # the nodes reading its topics drop its last messages: their fallbacks start at their
            # next tick, not once those messages are older than max_age_s
            self.ctl_pub["failed"].put(json.dumps({"node": node, "topics": sorted(set(ns.outputs.values()))}))

    def _spawn(self, members: list[str], run_json: str) -> subprocess.Popen:
        """Start the node process of `members` (one OS process) with the run file `run_json`."""
        proc = subprocess.Popen([sys.executable, "-m", "robot_stack.runtime.node_process", run_json, *members],
                                stdin=subprocess.DEVNULL, env=self.child_env)
        for n in members:
            self.procs[n] = proc   # the nodes of one process share its Popen
        return proc

    def _service_restarts(self) -> None:
        """Start again the processes whose restart is due (their old process gone), and let the
        ones started again rejoin the set once all their nodes are ready (liveliness token):
        `ctl/start` with the set's t0 and resume, so they tick on from the current tick."""
        now = time.monotonic()
        groups = self.spec.processes()
        for proc, due in list(self.pending_restart.items()):
            members = groups[proc]
            old = self.procs[members[0]]
            if now < due:
                continue
            if old.poll() is None:   # still running (it reported an error, or a kill is in flight)
                old.kill()
                continue
            del self.pending_restart[proc]
            for n in members:
                self.child_exit.pop(n, None)
                self.last_hb.pop(n, None)
                try:
                    os.unlink(stack_dump_path(self.run_json, n))
                except OSError:
                    pass
            run = json.loads(Path(self.run_json).read_text())
            others = [ep for name, ep in run["endpoints"].items() if name not in ("_connect", proc)]
            run["endpoints"]["_connect"][proc] = others   # every running process listens: connect to all
            path = Path(self.run_json).with_name(f"run_{proc}_{self.restarts[proc]}.json")
            path.write_text(json.dumps(run))
            new = self._spawn(members, str(path))
            self.restarting[proc] = now
            self._event("INFO", f"process {proc} ({', '.join(members)}) started again: pid {new.pid} "
                                f"(restart {self.restarts[proc]} of {self.spec.node(members[0]).restart_max})")
        for proc, since in list(self.restarting.items()):
            members = groups[proc]
            if all(n in self.alive for n in members):
                del self.restarting[proc]
                self.ctl_pub["start"].put(json.dumps({"t0": self.t0, "resume": True}))
                for n in members:
                    self.failed.discard(n)
                    self.last_hb[n] = now
                self._event("INFO", f"process {proc} ({', '.join(members)}) rejoined the set at "
                                    f"t = {now - self.t0:.3f} s")
            elif now - since > self.spec.startup_timeout_s or self.procs[members[0]].poll() is not None:
                del self.restarting[proc]
                ns = self.spec.node(members[0])
                if ns.on_failure != "continue":
                    self.stop_requested = True
                self._event("ERROR", f"process {proc} ({', '.join(members)}) did not come back "
                                     f"(exit code {self.procs[members[0]].poll()}); "
                                     + ("the others continue on their fallbacks" if ns.on_failure == "continue"
                                        else "stopping the set"))

    def _drain(self) -> None:
        """Handle everything the processes sent: heartbeats, liveliness, events, telemetry; poll exits."""
        now = time.monotonic()
        while (s := self.hb_sub.try_recv()) is not None:
            self.last_hb[Keys.last(str(s.key_expr))] = now
        while (s := self.alive_sub.try_recv()) is not None:
            node = Keys.last(str(s.key_expr))
            if str(s.kind) == "SampleKind.PUT":
                self.alive.add(node)
                self.last_hb[node] = now
            else:
                self.alive.discard(node)
                if not self.stopping:
                    self._fail(node, "liveliness token vanished (process died)")
        while (s := self.event_sub.try_recv()) is not None:
            self._on_node_event(json.loads(s.payload.to_bytes()))
        while (s := self.tel_sub.try_recv()) is not None:
            try:
                batch = TelemetryBatch.from_bytes(s.payload.to_bytes())
            except ValueError:
                continue
            self.counters[batch.node] = batch.counters
            if self.recorder:
                self.recorder.add(batch)
        for name, p in self.procs.items():
            rc = p.poll()
            if rc is not None and name not in self.child_exit:
                self.child_exit[name] = rc
                if not self.stopping:
                    self._fail(name, f"process exited with code {rc}")
        # Heartbeats judge real time only: in distributed lockstep a node is idle until ticked,
        # and a hung one is caught by the tick timeout instead. If this loop itself was held up
        # for half the timeout, heartbeats may still be in flight: judge on the next round.
        held_up = now - self.last_drain > 0.5 * self.spec.heartbeat_timeout_s
        self.last_drain = now
        if held_up:
            for name in self.last_hb:
                self.last_hb[name] = max(self.last_hb[name], now - 0.5 * self.spec.heartbeat_timeout_s)
        if not self.stopping and not self.stop_requested and self.started and self.mode == "realtime":
            for name, t in self.last_hb.items():
                if now - t > self.spec.heartbeat_timeout_s and name in self.procs and name not in self.child_exit \
                        and name not in self.failed:
                    self._fail(name, f"no heartbeat for {1e3 * (now - t):.1f} ms (hung); SIGKILL")
                    self._kill_hung(name)

    def _kill_hung(self, name: str) -> None:
        """SIGKILL a hung node after asking it for its Python stacks (SIGUSR1, written by its
        faulthandler to <run dir>/<node>.stack; at most STACK_DUMP_WAIT_S), and record them as
        the node's error: where its control loop was stuck."""
        proc = self.procs[name]
        path = Path(stack_dump_path(self.run_json, name))
        try:
            os.kill(proc.pid, signal.SIGUSR1)
        except ProcessLookupError:
            pass
        deadline = time.monotonic() + STACK_DUMP_WAIT_S
        while time.monotonic() < deadline and not (path.is_file() and path.stat().st_size > 0):
            time.sleep(0.002)
        time.sleep(0.005)   # let a dump that has started finish
        proc.kill()
        try:
            stacks = path.read_text(encoding="utf-8", errors="replace").strip()
        except OSError:
            stacks = ""
        text = (f"stacks of node {name} when it was declared hung:\n{stacks}" if stacks else
                f"no stacks from node {name} within {1e3 * STACK_DUMP_WAIT_S:.0f} ms of SIGUSR1: the process "
                f"did not run (stopped, or starved of CPU)")
        if self.recorder:
            self.recorder.event(f"/nodes/{name}/errors", "ERROR", text, time.monotonic() - self.t0 if self.t0 else 0.0)
        self.announce(f"[{name}] {text}")

    def _on_node_event(self, ev: dict) -> None:
        node, level, text = ev.get("node", "?"), ev.get("level", "INFO"), ev.get("text", "")
        if level == "SUMMARY":  # final counters; the exit code is taken from the process itself
            self.counters[node] = dict(ev.get("counters", {}))
            return
        if self.recorder:
            self.recorder.event(f"/nodes/{node}/errors", level, text, ev.get("wall", self.t0) - self.t0)
        if level == "ERROR":
            self.announce(f"[{node}] {text}")
            if not self.stopping:
                self._fail(node, "reported an error (see /nodes/%s/errors)" % node)

    # -- the run -------------------------------------------------------------------
    def run(self, duration_s: float) -> RunResult:
        import zenoh

        spec = self.spec
        names = [n.name for n in spec.nodes]
        groups = spec.processes()   # OS process -> its nodes
        procs = list(groups)
        ports = free_tcp_ports(len(procs) + 1)
        security = run_security(spec, self.keys)   # None unless [transport] security = "tls"
        eps = {"_launcher": endpoint(ports[0], security)}
        eps.update({g: endpoint(p, security) for g, p in zip(procs, ports[1:])})
        # Each process connects to the launcher and to the processes started before it: a full mesh.
        eps["_connect"] = {g: [eps["_launcher"]] + [eps[m] for m in procs[:i]] for i, g in enumerate(procs)}
        display_hz = 0.0
        if self.record_path:
            self.recorder = Recorder(self.record_path, self.run_id)  # its threads keep the normal policy
            display_hz = attach_scenes(self.recorder, spec)
        run_dir = Path(tempfile.mkdtemp(prefix=f"robot_stack_{self.run_id}_"))
        run_json = run_dir / "run.json"
        self.run_json = str(run_json)
        run_json.write_text(json.dumps({"spec": spec.to_dict(), "run_id": self.run_id, "mode": self.mode,
                                        "endpoints": eps, "launcher_pid": os.getpid(),
                                        "display_rate_hz": display_hz}))
        self.stopping = False
        old_handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        # The watchdog runs below every node's priority but above the rest of the machine.
        fifo = self.mode == "realtime" and spec.realtime_policy == "fifo" and \
            set_realtime_policy("fifo", watchdog_priority(spec)) is None
        session = zenoh.open(session_config([eps["_launcher"]], [], spec.zenoh_config, low_latency_transport(spec, self.mode),
                                      security))
        try:
            self.hb_sub = session.declare_subscriber(self.keys.heartbeat(), zenoh.handlers.FifoChannel(100000))
            self.alive_sub = session.liveliness().declare_subscriber(self.keys.alive(), zenoh.handlers.FifoChannel(1000),
                                                                     history=True)
            self.event_sub = session.declare_subscriber(self.keys.event(), zenoh.handlers.FifoChannel(10000))
            self.tel_sub = session.declare_subscriber(self.keys.telemetry(), zenoh.handlers.FifoChannel(100000))
            self.done_q: queue.SimpleQueue = queue.SimpleQueue()
            self.done_sub = session.declare_subscriber(
                self.keys.ctl("done/*"), lambda s: self.done_q.put((Keys.last(str(s.key_expr)), s.payload.to_bytes())))
            block = zenoh.CongestionControl.BLOCK
            self.ctl_pub = {k: session.declare_publisher(self.keys.ctl(k), congestion_control=block)
                            for k in ["start", "stop", "failed"] + [f"tick/{n}" for n in names]}
            env = dict(os.environ)
            root = str(Path(__file__).resolve().parents[2])
            env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
            env.update(single_threaded_math_env(env))
            if self.mode == "realtime":
                # a real-time run is not reproducible bit for bit anyway (its ticks follow the
                # clock): its nodes take proxsuite's vectorised build (a ~10-25 % faster WBC
                # solve) unless the user chose one (robot_stack/proxsuite_variant.py)
                env.setdefault("ROBOT_STACK_PROXSUITE", "auto")
            self.child_env = env
            for members in groups.values():
                self._spawn(members, str(run_json))
            self.announce(f"[launch] {spec.name}: {len(groups)} processes, mode {self.mode}, run {self.run_id}, "
                          f"pids " + " ".join(f"{n}={p.pid}" for n, p in self.procs.items()))
            if self.recorder:
                write_header(self.recorder, spec, self.mode, {n: p.pid for n, p in self.procs.items()})
            if self._wait_ready():
                gc.collect()
                gc.freeze()  # no long full collections in the watch loop
                self.t0 = time.monotonic() + START_DELAY_S
                self.ctl_pub["start"].put(json.dumps({"t0": self.t0}))
                self.started = True
                self._event("INFO", f"started: t0 = monotonic {self.t0:.6f}, duration {duration_s} s")
                self.announce("[launch] READY " + json.dumps({
                    "run_id": self.run_id, "launcher_endpoint": eps["_launcher"], "prefix": spec.prefix,
                    "pids": {n: p.pid for n, p in self.procs.items()}, "t0": self.t0}))
                if self.mode == "realtime":
                    self._watch_realtime(duration_s)
                else:
                    self._drive_lockstep(duration_s)
            self._stop_all()
        finally:
            for s, h in old_handlers.items():
                signal.signal(s, h)
            if fifo:
                set_normal_policy()  # before waiting for any child (see _stop_all)
            for p in self.procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
            if self.recorder:
                summaries = {n: {"pid": p.pid, "exit_code": self.child_exit.get(n, p.returncode)}
                             for n, p in self.procs.items()}
                for n, c in self.counters.items():
                    summaries.setdefault(n, {}).update(c)
                self.recorder.close(summaries)
            session.close()
            shutil.rmtree(run_dir, ignore_errors=True)
        if self.signal is not None:
            code = EXIT_SIGINT if self.signal == signal.SIGINT else EXIT_SIGTERM
        elif self.failure is not None:
            code = EXIT_FAILED
        else:
            code = 0 if all(rc == 0 for rc in self.child_exit.values()) else EXIT_FAILED
        return RunResult(code, self.failure, {n: p.pid for n, p in self.procs.items()}, dict(self.child_exit),
                         self.counters, self.signal)

    def _wait_ready(self) -> bool:
        give_up = time.monotonic() + self.spec.startup_timeout_s
        while len(self.alive) < len(self.procs):
            self._drain()
            if self.stop_requested or self.signal is not None:
                return False
            if time.monotonic() > give_up:
                missing = sorted(set(self.procs) - self.alive)
                self._fail(missing[0], f"not ready within {self.spec.startup_timeout_s} s (waiting for {missing})")
                return False
            time.sleep(MONITOR_PERIOD_S)
        return True

    def _watch_realtime(self, duration_s: float) -> None:
        end = self.t0 + duration_s
        # real time: [recording] flush_period_s (a killed launcher's file ends at its last flush)
        flush_period = self.recorder.settings.flush_period_s if self.recorder else RECORD_FLUSH_PERIOD_S
        next_flush = time.monotonic() + flush_period
        while time.monotonic() < self.t0:
            time.sleep(MONITOR_PERIOD_S)
            self._drain()
        cpu0, wall0 = self._cpu_sample(), time.monotonic()
        while time.monotonic() < end and not self.stop_requested and self.signal is None:
            time.sleep(MONITOR_PERIOD_S)
            self._drain()
            if self.pending_restart or self.restarting:
                self._service_restarts()
            if self.recorder and time.monotonic() >= next_flush:
                self.recorder.flush()   # on a fixed grid: a flush's own time does not stretch the period
                next_flush = max(next_flush + flush_period, time.monotonic())
        self._record_cpu(cpu0, self._cpu_sample(), time.monotonic() - wall0)
        if self.signal is not None:
            self._event("INFO", f"signal {signal.Signals(self.signal).name}: stopping the set")

    def _cpu_sample(self) -> dict[str, dict[int, int]]:
        """Every thread's CPU ns of every node process and of this launcher."""
        pids = {"_launcher": os.getpid(), **{n.process_name: self.procs[n.name].pid for n in self.spec.nodes
                                             if n.name in self.procs}}
        return {name: thread_cpu_ns(pid) for name, pid in pids.items()}

    def _record_cpu(self, before: dict, after: dict, window_s: float) -> None:
        """The set's CPU over the run (cores: CPU seconds per second, every thread) to /launch/cpu."""
        if not self.recorder or window_s <= 0:
            return
        per = {name: cpu_between(before[name], after.get(name, {})) / window_s for name in before}
        self.recorder.log_json("/launch/cpu", {"window_s": window_s, "cores": sum(per.values()),
                                               "cores_by_process": per})

    def _drive_lockstep(self, duration_s: float) -> None:
        """The simulated clock of distributed lockstep: tick one node at a time, in the in-process order."""
        published: dict[str, int] = {}
        node_inputs = {n.name: [i.topic for i in n.inputs.values()] for n in self.spec.nodes}
        next_flush = time.monotonic() + RECORD_FLUSH_PERIOD_S
        for t_ns, i in schedule(self.spec, duration_s):
            name = self.spec.nodes[i].name
            expect = {topic: published[topic] for topic in node_inputs[name] if topic in published}
            command = json.dumps({"t_ns": t_ns, "expect": expect})
            self.ctl_pub[f"tick/{name}"].put(command)
            give_up = time.monotonic() + LOCKSTEP_TICK_TIMEOUT_S
            resend = time.monotonic() + LOCKSTEP_RESEND_S
            while True:
                try:
                    who, payload = self.done_q.get(timeout=MONITOR_PERIOD_S)
                except queue.Empty:
                    self._drain()
                    if self.failure or self.signal is not None:  # lockstep cannot go on without a node
                        return
                    now = time.monotonic()
                    if now > give_up:
                        self._fail(name, f"no reply to tick t={t_ns * 1e-9:.6f} within {LOCKSTEP_TICK_TIMEOUT_S} s")
                        return
                    if now > resend:   # the command (or its reply) was lost: the node answers a repeat once
                        self.ctl_pub[f"tick/{name}"].put(command)
                        resend = now + LOCKSTEP_RESEND_S
                    continue
                reply = json.loads(payload)
                if who == name and reply.get("t_ns", t_ns) == t_ns:   # (not a late answer to a repeated earlier tick)
                    break
            if reply.get("error"):
                self._drain()
                self._fail(name, "raised during its tick")
                return
            published.update(reply["published"])
            if time.monotonic() >= next_flush:
                self._drain()
                if self.recorder:
                    self.recorder.flush()
                next_flush = time.monotonic() + RECORD_FLUSH_PERIOD_S
                if self.failure or self.signal is not None:
                    return

    def _stop_all(self) -> None:
        """ctl/stop, then SIGTERM, then SIGKILL; keeps draining so the final telemetry is recorded.

        The launcher leaves SCHED_FIFO first: a node's last exiting thread may sit at a lower
        FIFO priority on the launcher's core (Zenoh's SHM watchdog runs at FIFO 1), and the
        launcher polling waitpid above it can starve it for minutes (the launcher at 100 % of
        its core, the node's exit stuck in exit_mmap)."""
        self.stopping = True
        set_normal_policy()
        self.ctl_pub["stop"].put(b"stop")
        deadline = time.monotonic() + self.spec.stop_timeout_s
        terminated = False
        while any(p.poll() is None for p in self.procs.values()):
            self._drain()
            now = time.monotonic()
            if now > deadline and not terminated:
                for p in self.procs.values():
                    if p.poll() is None:
                        p.terminate()
                terminated = True
                deadline = now + self.spec.stop_timeout_s
            elif now > deadline and terminated:
                for n, p in self.procs.items():
                    if p.poll() is None:
                        self._event("WARN", f"node {n} ignored SIGTERM; SIGKILL")
                        p.kill()
                break
            time.sleep(MONITOR_PERIOD_S)
        for p in self.procs.values():
            p.wait()
        # Telemetry published just before exit may still be in flight on loopback.
        settle = time.monotonic() + 0.1
        while time.monotonic() < settle:
            self._drain()
            time.sleep(MONITOR_PERIOD_S)
        for n, p in self.procs.items():
            self.child_exit.setdefault(n, p.returncode)
        self._event("INFO", "stopped: exit codes " + ", ".join(f"{n}={self.child_exit.get(n)}" for n in self.procs))
