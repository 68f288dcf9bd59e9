"""The launch config: which nodes run, their classes, rates, ports, CPUs, params and budgets.

Schema (TOML; every key is validated before any process starts):

    [launch]      name = "demo", seed = 0, duration_s = 10.0, mode = "realtime"
    [transport]   prefix = "robot_stack", zenoh_config = "path.json5" (optional: replaces the
                  embedded peer-on-127.0.0.1 config; relative to the launch file),
                  data_plane = "plain" (default: Zenoh's default publishers for node outputs) |
                  "express" (sent unbatched at Zenoh's REAL_TIME priority; no clear gain on
                  two cores); telemetry always goes at DATA_LOW, below the outputs,
                  lowlatency = false (default) | true: Zenoh's low-latency unicast transport
                  in real-time runs (each put written to the link by the calling thread: no TX
                  queue, no batching; it has no QoS, so data_plane must be "plain" and
                  priorities do not apply; it brings the cart-pole loop's p99 down by about
                  0.5 ms). Lockstep modes keep the default transport: this one has
                  lost messages, and their tick protocol needs every one.
                  security = "none" (default: the embedded config above, unchanged) | "tls":
                  every session on tls/ endpoints only, mutual TLS with the certificates
                  of `certificates = "DIR"` (made by `robot-stack certs DIR`; relative to
                  the launch file; its files are checked when the set starts, not at load),
                  presenting host `certificate = "localhost"` (default) of DIR, and Zenoh's
                  access control: deny by default, allow the run's own keys
                  `<prefix>/<run_id>/**` to the hosts of DIR (zenoh_transport.run_security),
    [health]      heartbeat_period_s, heartbeat_timeout_s, startup_timeout_s, stop_timeout_s,
                  on_failure = "stop" (stop the set) | "continue" (keep the others running on
                  their fallbacks until the duration ends; the exit code still reports it):
                  the default of every node's own on_failure
    [timing]      spin_s (busy-wait before each deadline), realtime_policy = "fifo" | "other",
                  realtime_priority, telemetry_period_s
    [budgets]     max_deadline_miss_fraction
    [nodes.NAME]  class = "package.module:Class", rate_hz > 0, offset_s in [0, 1/rate_hz),
                  tick_grid_s (optional: floor each tick onto this grid, e.g. the plant's period),
                  priority (optional SCHED_FIFO priority of the control thread, 1..99; default
                  rate-monotonic above [timing] realtime_priority (Zenoh's threads). A long-running
                  node set below that base lets Zenoh's threads of the nodes sharing its CPU
                  preempt it, e.g. a 70 Hz MPC beside a 1 kHz estimator),
                  transport_priority (optional SCHED_FIFO priority of this node's Zenoh threads,
                  1..99; default [timing] realtime_priority: e.g. a 400 Hz node beside a long
                  MPC step gets its messages through while the MPC runs above the base),
                  cpus = [core, ...] (optional), stamp_from = "port" (optional),
                  process = "NAME" (optional: nodes naming the same process run in one OS
                  process, one Zenoh session and one control thread per node; they must
                  share their cpus; default: each node its own process),
                  inputs.PORT = { topic = "...", max_age_s = ..., record_arrival = false,
                                  wait_s = 0.0, wait_age_s = ..., wait_poll_s = 0.0 },
                  outputs.PORT = "topic",
                  params = { ... } (the node's own table; file paths relative to configs/),
                  budget = { min_rate_hz, compute_p99_ms, latency_p99_ms = { TOPIC = ms },
                             arrival_latency_p99_ms = { TOPIC = ms } },
                  on_failure = "stop" | "continue" (optional; default [health] on_failure):
                  what the set does when THIS node dies, hangs or reports an error, once its
                  restarts (below) are used up,
                  restart = { max = 0, backoff_s = 0.5 } (optional, real time only): the
                  launcher starts a dead or hung node's process again, at most `max` times in
                  the run (0: never), each `backoff_s` s (>= 0) after the failure was noticed;
                  the new process joins the running set at the next tick of its own grid
                  (same t0), and the set keeps running meanwhile whatever on_failure says. Nodes
                  sharing a process restart together and must have the same restart table.

    [faults.TOPIC] (optional, real time only; TOPIC quoted, e.g. [faults."b1_z1/tau"]): faults
                  injected into the messages of TOPIC on the publishing side (the node that
                  owns the topic; robot_stack/runtime/fault_injection.py), inside the window
                  start_s <= t < stop_s of the set's clock:
                  loss = 0.0 (probability that a message is not sent),
                  delay_ms = 0.0 and delay_fraction = 0.0 (that fraction of the messages is
                  sent delay_ms late, from a timer thread of the publisher),
                  duplicate = 0.0 (probability that a message is sent twice),
                  reorder = 0.0 (probability that a message is held back and sent after the
                  next one),
                  corrupt = "none" | "nan" | "inf" | "malformed" | "wrong_version" and
                  corrupt_rate_hz = 1000.0: a junk flood at that rate, besides the valid
                  messages: a copy of the newest message with every value NaN (or inf), a
                  truncated copy, or a copy with the next schema version,
                  start_s = 0.0, stop_s = inf (> start_s), seed = 0 (integer >= 0; with the
                  launch seed, the random stream of the topic's faults).
                  TOPIC must be published by a node of the set; a table whose faults are all
                  zero (corrupt = "none") injects nothing and adds nothing to the publish path.
                  The publisher counts what it did (telemetry counters fault/TOPIC/{sent,
                  dropped, delayed, duplicated, reordered, corrupted}); the receivers count what
                  they refused (in/TOPIC/rejected_{malformed, version, schema, nonfinite, old}).

Fault policy (real time): the launcher notices a failure within about heartbeat_timeout_s
(a hang) or a few ms (a dead process: its liveliness token vanishes) and names the node's
topics on ctl/failed; the nodes that read them drop its last messages and take their own
fallbacks at their next tick (before the notice: once those messages are older than their
max_age_s). README "Fault policy" gives what each loss does in the B1 + Z1 sets.

Latency of an input, two measures: `latency` is the age of a message (tick time minus the
stamp of the data it derives from) at the first tick that uses it, so it includes the wait
for this node's next tick; `arrival latency` (inputs with record_arrival = true, real time
only) is its arrival time minus the wall stamp of that source data, taken on Zenoh's
receiving thread: for a plant's command input, the time a measurement takes to come back
as a command, without the plant's own sampling.

Waiting for a fresh input (real time only): with wait_s > 0 a tick, once due, waits up to
wait_s for a sample of PORT whose source measurement is at most wait_age_s old (the tick's
scheduled time minus its wall stamp; both measured from the schedule, so a tick that wakes
late does not wait for a newer sample than an on-time one) before it steps, asleep
meanwhile: the input's subscription callback wakes it
when a sample arrives. So a node ticking early in the period starts as soon as this period's
data is in (a chain plant -> estimator -> controller runs at the speed of its messages, not of
fixed phases), and a late sample costs at most wait_s before the tick runs on what it has. Its
compute time is counted from the end of the wait. With wait_poll_s > 0 (< wait_s) the input
has no callback: Zenoh keeps its newest sample (a ring channel, no Python on Zenoh's thread)
and a waiting tick looks for it every wait_poll_s. A Python callback costs the receiving
process on the order of 100 us a message more than a polled channel; the
price is up to wait_poll_s of extra wait, and its arrival time (record_arrival) is the poll's
that found it.

Nodes are listed in file order; that order breaks ties between nodes due at the same
instant in lockstep (so a plant at t publishes before its estimator at t reads).
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

from robot_stack.config import Config, ConfigError, check_keys
from robot_stack.runtime.node import load_node_class

MODES = ("realtime", "lockstep", "distributed-lockstep")
DATA_PLANES = ("express", "plain")
SECURITY_MODES = ("none", "tls")

# The keys each table may hold (any other is a ConfigError naming it, with its close matches).
TABLE_KEYS = {
    "": ("launch", "transport", "health", "timing", "budgets", "nodes", "faults"),
    "launch": ("name", "seed", "duration_s", "mode"),
    "transport": ("prefix", "zenoh_config", "data_plane", "lowlatency", "security", "certificates", "certificate"),
    "health": ("heartbeat_period_s", "heartbeat_timeout_s", "startup_timeout_s", "stop_timeout_s", "on_failure"),
    "timing": ("spin_s", "realtime_policy", "realtime_priority", "telemetry_period_s"),
    "budgets": ("max_deadline_miss_fraction",),
}
NODE_KEYS = ("class", "rate_hz", "offset_s", "tick_grid_s", "priority", "transport_priority", "cpus", "stamp_from",
             "process", "inputs", "outputs", "params", "budget", "on_failure", "restart")
RESTART_KEYS = ("max", "backoff_s")
FAILURE_POLICIES = ("stop", "continue")
INPUT_KEYS = ("topic", "max_age_s", "record_arrival", "wait_s", "wait_age_s", "wait_poll_s")
BUDGET_KEYS = ("min_rate_hz", "compute_p99_ms", "latency_p99_ms", "arrival_latency_p99_ms")
FAULT_KEYS = ("loss", "delay_ms", "delay_fraction", "duplicate", "reorder", "corrupt", "corrupt_rate_hz", "start_s",
              "stop_s", "seed")
CORRUPTIONS = ("none", "nan", "inf", "malformed", "wrong_version")
KEY_RESERVED = "*$?#"   # Zenoh's wildcards and reserved characters: not in a topic or a prefix


def _key_expr(table: Config, key: str, default: object = None) -> str:
    """The string at `key` of `table` as one part of a Zenoh key: non-empty '/'-separated
    chunks without wildcards; a ConfigError naming the key otherwise."""
    value = table.string(key) if default is None else table.string(key, default)
    if not value or any(not chunk for chunk in value.split("/")) or any(c in value for c in KEY_RESERVED):
        raise ConfigError(f"{table.source}: key '{table._key(key)}' must be a Zenoh key: non-empty chunks "
                          f"separated by '/', none of {list(KEY_RESERVED)}; got {value!r}")
    return value


@dataclass(frozen=True)
class InputSpec:
    port: str
    topic: str
    max_age_s: float
    record_arrival: bool = False
    wait_s: float = 0.0
    wait_age_s: float = 0.0
    wait_poll_s: float = 0.0


@dataclass(frozen=True)
class FaultSpec:
    """[faults.TOPIC]: what the publisher of `topic` does to its messages (see the module docstring)."""

    topic: str
    loss: float = 0.0
    delay_ms: float = 0.0
    delay_fraction: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: str = "none"
    corrupt_rate_hz: float = 1000.0
    start_s: float = 0.0
    stop_s: float = math.inf
    seed: int = 0

    @property
    def active(self) -> bool:
        """Whether it injects anything (else no wrapper is built)."""
        return bool(self.loss or self.delay_fraction or self.duplicate or self.reorder or self.corrupt != "none")


@dataclass(frozen=True)
class NodeSpec:
    name: str
    class_path: str
    rate_hz: float
    offset_s: float
    cpus: tuple[int, ...]
    inputs: dict[str, InputSpec]
    outputs: dict[str, str]
    stamp_from: str | None
    params: dict
    seed: int
    min_rate_hz: float
    compute_p99_ms: float | None
    latency_p99_ms: dict[str, float]
    tick_grid_s: float = 0.0
    arrival_latency_p99_ms: dict[str, float] = field(default_factory=dict)
    priority: int | None = None
    transport_priority: int | None = None
    process: str = ""   # the OS process it runs in ("": its own, named after the node)
    on_failure: str = "stop"        # "stop" | "continue": the set's answer to this node's failure
    restart_max: int = 0            # restarts of its process by the launcher (0: never)
    restart_backoff_s: float = 0.5  # s from a noticed failure to the restart

    @property
    def process_name(self) -> str:
        return self.process or self.name

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.rate_hz))

    @property
    def offset_ns(self) -> int:
        return int(round(self.offset_s * 1e9))

    @property
    def grid_ns(self) -> int:
        return int(round(self.tick_grid_s * 1e9))

    def tick_ns(self, k: int) -> int:
        """Time [ns] of tick k: offset + k * period, floored onto the tick grid when one is set.

        A 400 Hz node with a 1 ms grid ticks at 0, 2, 5, 7, 10 ... ms: on average at its rate,
        always in the same phase after the 1 kHz plant's ticks, so it never acts on an
        estimate one plant period older than it could (the plant holds commands between its
        own ticks anyway).
        """
        nominal = k * self.period_ns
        if self.grid_ns:
            nominal = (nominal // self.grid_ns) * self.grid_ns
        return self.offset_ns + nominal


@dataclass(frozen=True)
class LaunchSpec:
    name: str
    source: str
    seed: int
    duration_s: float
    mode: str
    prefix: str
    zenoh_config: str | None
    data_plane: str
    lowlatency: bool
    heartbeat_period_s: float
    heartbeat_timeout_s: float
    startup_timeout_s: float
    stop_timeout_s: float
    on_failure: str
    spin_s: float
    realtime_policy: str
    realtime_priority: int
    telemetry_period_s: float
    max_deadline_miss_fraction: float
    nodes: list[NodeSpec] = field(default_factory=list)
    security: str = "none"             # "none" | "tls" ([transport] security)
    certificates: str | None = None    # the certificate directory (absolute), with "tls"
    certificate: str = "localhost"     # the host certificate of that directory this set presents
    faults: dict[str, FaultSpec] = field(default_factory=dict)   # [faults.TOPIC], by topic

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    def processes(self) -> dict[str, list[str]]:
        """OS process name -> its nodes, in file order (a node without `process`: its own)."""
        out: dict[str, list[str]] = {}
        for n in self.nodes:
            out.setdefault(n.process_name, []).append(n.name)
        return out

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (sent to child processes and stored in recordings)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "LaunchSpec":
        d = dict(data)
        d.setdefault("data_plane", "plain")  # specs stored before the key existed ran Zenoh's defaults
        d.setdefault("lowlatency", False)
        d["faults"] = {t: FaultSpec(**f) for t, f in d.get("faults", {}).items()}
        nodes = []
        for n in d.pop("nodes"):
            n = dict(n)
            n["cpus"] = tuple(n["cpus"])
            n["inputs"] = {p: InputSpec(**i) for p, i in n["inputs"].items()}
            nodes.append(NodeSpec(**n))
        return cls(nodes=nodes, **d)


def _fifo_priority(cfg: Config, nt, name: str, key: str) -> int | None:
    """The optional SCHED_FIFO priority nodes.NAME.KEY (1..99) or None."""
    if nt.get(key, None) is None:
        return None
    value = nt.integer(key, min=1)
    if value > 99:
        raise ConfigError(f"{cfg.source}: key 'nodes.{name}.{key}' must be a SCHED_FIFO priority 1..99")
    return value


def _realtime_priority(cfg: Config, timing: Config) -> int:
    """[timing] realtime_priority: the SCHED_FIFO priority of Zenoh's threads, 1..99."""
    value = timing.integer("realtime_priority", min=1)
    if value > 99:
        raise ConfigError(f"{cfg.source}: key 'timing.realtime_priority' must be a SCHED_FIFO priority 1..99, "
                          f"got {value}")
    return value


def load_launch_config(path: str | os.PathLike, overrides: Iterable[str] = ()) -> LaunchSpec:
    """Read and validate a launch TOML; ConfigError naming the key on any problem."""
    cfg = Config.load(path)
    overrides = list(overrides)
    if overrides:
        cfg = cfg.with_overrides(overrides)
    return parse_launch_config(cfg, base_dir=Path(path).resolve().parent)


def parse_launch_config(cfg: Config, base_dir: Path | None = None) -> LaunchSpec:
    """Validate a launch config table (see the module docstring) into a LaunchSpec."""
    for table, keys in TABLE_KEYS.items():
        if not table or table in cfg:
            check_keys(cfg.table(table) if table else cfg, keys)
    launch = cfg.table("launch")
    transport = cfg.table("transport", {})
    health = cfg.table("health")
    timing = cfg.table("timing")
    budgets = cfg.table("budgets")
    seed = launch.integer("seed", 0, min=0)

    zenoh_config = transport.get("zenoh_config", None)
    if zenoh_config is not None:
        zenoh_config = transport.string("zenoh_config")
        p = Path(zenoh_config)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise ConfigError(f"{cfg.source}: key 'transport.zenoh_config': file not found: {p}")
        zenoh_config = str(p)

    default_on_failure = health.string("on_failure", "stop", choices=FAILURE_POLICIES)
    nodes_table = cfg.table("nodes")
    if not nodes_table.keys():
        raise ConfigError(f"{cfg.source}: key 'nodes' has no nodes")
    n_cpus = os.cpu_count() or 1  # CPUs outside this process's cpuset are dropped at run time, with a warning
    nodes: list[NodeSpec] = []
    classes: dict[str, type] = {}
    for index, name in enumerate(nodes_table.keys()):
        nt = nodes_table.table(name)
        if not name.replace("_", "").isalnum():
            raise ConfigError(f"{cfg.source}: key 'nodes.{name}': a node name may hold letters, digits and '_' only")
        check_keys(nt, NODE_KEYS)
        class_path = nt.string("class")
        try:
            cls = load_node_class(class_path)
        except Exception as exc:   # ValueError naming the path; an import may raise anything
            raise ConfigError(f"{cfg.source}: key 'nodes.{name}.class': {exc}") from exc
        classes[name] = cls
        rate_hz = nt.positive("rate_hz")
        offset_s = nt.number("offset_s", 0.0, min=0.0)
        if offset_s >= 1.0 / rate_hz:
            raise ConfigError(f"{cfg.source}: key 'nodes.{name}.offset_s' must be < the period {1.0 / rate_hz} s")
        tick_grid_s = nt.number("tick_grid_s", 0.0, min=0.0)
        if tick_grid_s > 1.0 / rate_hz:
            raise ConfigError(f"{cfg.source}: key 'nodes.{name}.tick_grid_s' must be <= the period {1.0 / rate_hz} s")
        priority, transport_priority = (_fifo_priority(cfg, nt, name, key) for key in ("priority", "transport_priority"))
        cpus = tuple(nt.get("cpus", [], type=list))
        for c in cpus:
            if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c < n_cpus:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.cpus': {c!r} is not a CPU of this "
                                  f"machine (0..{n_cpus - 1})")
        inputs_t = nt.table("inputs", {})
        inputs: dict[str, InputSpec] = {}
        for port in inputs_t.keys():
            if port not in cls.INPUTS:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.inputs.{port}': {class_path} has no input "
                                  f"port {port!r} (it has {sorted(cls.INPUTS)})")
            it = inputs_t.table(port)
            check_keys(it, INPUT_KEYS)
            record_arrival = it.get("record_arrival", False, type=bool)
            wait_s = it.number("wait_s", 0.0, min=0.0)
            if wait_s >= 1.0 / rate_hz:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.inputs.{port}.wait_s' must be < the period "
                                  f"{1.0 / rate_hz} s")
            wait_age_s = it.positive("wait_age_s") if wait_s > 0 else it.number("wait_age_s", 0.0, min=0.0)
            wait_poll_s = it.number("wait_poll_s", 0.0, min=0.0)
            if wait_poll_s > 0 and not wait_poll_s < wait_s:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.inputs.{port}.wait_poll_s' must be < its "
                                  f"wait_s ({wait_s} s)")
            inputs[port] = InputSpec(port, _key_expr(it, "topic"), it.positive("max_age_s"), record_arrival,
                                     wait_s, wait_age_s, wait_poll_s)
        for port in cls.INPUTS:
            if port not in inputs:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.inputs.{port}' is missing "
                                  f"({class_path} reads it)")
        outputs_t = nt.table("outputs", {})
        outputs: dict[str, str] = {}
        for port in outputs_t.keys():
            if port not in cls.OUTPUTS:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.outputs.{port}': {class_path} has no output "
                                  f"port {port!r} (it has {sorted(cls.OUTPUTS)})")
            outputs[port] = _key_expr(outputs_t, port)
        stamp_from = nt.string("stamp_from") if "stamp_from" in nt else getattr(cls, "STAMP_FROM", None)
        if stamp_from is not None and stamp_from not in inputs:
            raise ConfigError(f"{cfg.source}: key 'nodes.{name}.stamp_from': {stamp_from!r} is not an input port")
        budget = nt.table("budget", {})
        check_keys(budget, BUDGET_KEYS)
        latency = budget.table("latency_p99_ms", {})
        latency_p99 = {topic: latency.positive(topic) for topic in latency.keys()}
        for topic in latency_p99:
            if topic not in {i.topic for i in inputs.values()}:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.budget.latency_p99_ms.{topic}': "
                                  f"node {name!r} does not read topic {topic!r}")
        arrival = budget.table("arrival_latency_p99_ms", {})
        arrival_p99 = {topic: arrival.positive(topic) for topic in arrival.keys()}
        for topic in arrival_p99:
            if topic not in {i.topic for i in inputs.values() if i.record_arrival}:
                raise ConfigError(f"{cfg.source}: key 'nodes.{name}.budget.arrival_latency_p99_ms.{topic}': "
                                  f"node {name!r} has no input on topic {topic!r} with record_arrival = true")
        compute_p99 = budget.get("compute_p99_ms", None)
        process = nt.string("process", "")
        if process and not process.replace("_", "").isalnum():
            raise ConfigError(f"{cfg.source}: key 'nodes.{name}.process': a process name may hold letters, digits "
                              f"and '_' only")
        on_failure = nt.string("on_failure", default_on_failure, choices=FAILURE_POLICIES)
        restart = nt.table("restart", {})
        check_keys(restart, RESTART_KEYS)
        restart_max = restart.integer("max", 0, min=0)
        restart_backoff_s = restart.number("backoff_s", 0.5, min=0.0)
        nodes.append(NodeSpec(
            name=name, class_path=class_path, rate_hz=rate_hz, offset_s=offset_s, tick_grid_s=tick_grid_s, priority=priority,
            transport_priority=transport_priority, cpus=cpus,
            inputs=inputs, outputs=outputs, stamp_from=stamp_from,
            params=nt.table("params", {}).to_dict(), seed=seed * 1000 + index,
            min_rate_hz=budget.number("min_rate_hz", 0.0, min=0.0),
            compute_p99_ms=None if compute_p99 is None else budget.positive("compute_p99_ms"),
            latency_p99_ms=latency_p99, arrival_latency_p99_ms=arrival_p99, process=process,
            on_failure=on_failure, restart_max=restart_max, restart_backoff_s=restart_backoff_s,
        ))

    # Processes: a process named after a node holds that node; its nodes share its CPUs.
    names = {n.name for n in nodes}
    groups: dict[str, list[NodeSpec]] = {}
    for n in nodes:
        groups.setdefault(n.process_name, []).append(n)
    for proc, members in groups.items():
        if proc in names and all(m.name != proc for m in members):
            raise ConfigError(f"{cfg.source}: key 'nodes.{members[0].name}.process': {proc!r} is another node's "
                              f"own process; name the shared process differently")
        if len({(m.restart_max, m.restart_backoff_s) for m in members}) > 1:
            raise ConfigError(f"{cfg.source}: key 'nodes.{members[-1].name}.restart': nodes {[m.name for m in members]} "
                              f"share process {proc!r} but not their restart table (a process restarts whole)")
        if len({m.cpus for m in members}) > 1:
            raise ConfigError(f"{cfg.source}: key 'nodes.{members[-1].name}.cpus': nodes {[m.name for m in members]} "
                              f"share process {proc!r} but not "
                              f"their cpus ({[list(m.cpus) for m in members]}): a process has one CPU set")

    # The graph: one publisher per topic, every read topic published, schemas agree.
    publishers: dict[str, tuple[str, str]] = {}
    for n in nodes:
        for port, topic in n.outputs.items():
            if topic in publishers:
                other = publishers[topic]
                raise ConfigError(f"{cfg.source}: key 'nodes.{n.name}.outputs.{port}': topic {topic!r} is published by "
                                  f"both 'nodes.{other[0]}.outputs.{other[1]}' and 'nodes.{n.name}.outputs.{port}'")
            publishers[topic] = (n.name, port)
    for n in nodes:
        for port, inp in n.inputs.items():
            if inp.topic not in publishers:
                raise ConfigError(f"{cfg.source}: key 'nodes.{n.name}.inputs.{port}': topic {inp.topic!r} "
                                  f"has no publisher")
            pub_node, pub_port = publishers[inp.topic]
            sent = classes[pub_node].OUTPUTS[pub_port]
            read = classes[n.name].INPUTS[port]
            if sent != read:
                raise ConfigError(f"{cfg.source}: key 'nodes.{n.name}.inputs.{port}': topic {inp.topic!r}: "
                                  f"'{pub_node}.{pub_port}' sends {sent.key} but '{n.name}.{port}' reads {read.key}")

    hb_period = health.positive("heartbeat_period_s")
    hb_timeout = health.positive("heartbeat_timeout_s")
    slowest = max(nodes, key=lambda n: 1.0 / n.rate_hz)
    if hb_timeout <= hb_period + 1.0 / slowest.rate_hz:
        raise ConfigError(f"{cfg.source}: key 'health.heartbeat_timeout_s' ({hb_timeout} s) must exceed "
                          f"heartbeat_period_s plus the longest node period ({slowest.name}: "
                          f"{1.0 / slowest.rate_hz} s), or healthy nodes would be declared hung")
    data_plane = transport.string("data_plane", "plain", choices=DATA_PLANES)
    lowlatency = transport.get("lowlatency", False, type=bool)
    if lowlatency and data_plane != "plain":
        raise ConfigError(f"{cfg.source}: key 'transport.lowlatency': Zenoh's low-latency transport has no QoS, "
                          f"so data_plane must be 'plain' (got {data_plane!r})")
    if lowlatency and zenoh_config is not None:
        raise ConfigError(f"{cfg.source}: key 'transport.lowlatency': set it in the Zenoh config file "
                          f"({zenoh_config}: transport/unicast/lowlatency), which replaces the embedded config")
    security, certificates, certificate = _security(cfg, transport, base_dir)
    faults = _faults(cfg, set(publishers))
    return LaunchSpec(
        name=launch.string("name"),
        source=cfg.source,
        seed=seed,
        duration_s=launch.positive("duration_s"),
        mode=launch.string("mode", "realtime", choices=MODES),
        prefix=_key_expr(transport, "prefix", "robot_stack"),
        zenoh_config=zenoh_config,
        data_plane=data_plane,
        lowlatency=lowlatency,
        heartbeat_period_s=hb_period,
        heartbeat_timeout_s=hb_timeout,
        startup_timeout_s=health.positive("startup_timeout_s"),
        stop_timeout_s=health.positive("stop_timeout_s"),
        on_failure=default_on_failure,
        spin_s=timing.number("spin_s", min=0.0),
        realtime_policy=timing.string("realtime_policy", choices=("fifo", "other")),
        realtime_priority=_realtime_priority(cfg, timing),
        telemetry_period_s=timing.positive("telemetry_period_s"),
        max_deadline_miss_fraction=budgets.number("max_deadline_miss_fraction", min=0.0, max=1.0),
        nodes=nodes,
        security=security,
        certificates=certificates,
        certificate=certificate,
        faults=faults,
    )


def _faults(cfg: Config, published: set[str]) -> dict[str, FaultSpec]:
    """[faults.TOPIC] tables (see the module docstring): every key checked, TOPIC published."""
    table = cfg.table("faults", {})
    out: dict[str, FaultSpec] = {}
    for topic in table.keys():
        ft = table.table(topic)
        check_keys(ft, FAULT_KEYS)
        if topic not in published:
            raise ConfigError(f"{cfg.source}: key 'faults.{topic}': no node publishes topic {topic!r} "
                              f"(published: {sorted(published)})")
        probs = {k: ft.number(k, 0.0, min=0.0, max=1.0) for k in ("loss", "delay_fraction", "duplicate", "reorder")}
        delay_ms = ft.number("delay_ms", 0.0, min=0.0)
        if probs["delay_fraction"] > 0 and delay_ms <= 0:
            raise ConfigError(f"{cfg.source}: key 'faults.{topic}.delay_ms' must be > 0 with delay_fraction > 0")
        start_s = ft.number("start_s", 0.0, min=0.0)
        stop_s = ft.number("stop_s") if "stop_s" in ft else math.inf
        if not stop_s > start_s:
            raise ConfigError(f"{cfg.source}: key 'faults.{topic}.stop_s' must be > start_s ({start_s}), got {stop_s}")
        out[topic] = FaultSpec(topic=topic, delay_ms=delay_ms, corrupt=ft.string("corrupt", "none", choices=CORRUPTIONS),
                               corrupt_rate_hz=ft.positive("corrupt_rate_hz", 1000.0), start_s=start_s, stop_s=stop_s,
                               seed=ft.integer("seed", 0, min=0), **probs)
    return out


def _security(cfg: Config, transport: Config, base_dir: Path | None) -> tuple[str, str | None, str]:
    """[transport] security, certificates (resolved against the launch file's directory) and
    certificate (a host name of that directory). The files themselves are checked when the set
    starts (zenoh_transport.run_security): they are made per machine and never committed."""
    from robot_stack.runtime.certificates import CertificateError, check_host_name

    security = transport.string("security", "none", choices=SECURITY_MODES)
    if security == "none":
        for key in ("certificates", "certificate"):
            if key in transport:
                raise ConfigError(f"{cfg.source}: key 'transport.{key}' is set but security is 'none' "
                                  f"(set security = \"tls\" to use it)")
        return security, None, "localhost"
    if "certificates" not in transport:
        raise ConfigError(f"{cfg.source}: key 'transport.certificates' is missing: security = \"tls\" needs "
                          f"the directory made by `robot-stack certs DIR`")
    raw = transport.string("certificates")
    if not raw:
        raise ConfigError(f"{cfg.source}: key 'transport.certificates' must name a directory, got ''")
    path = Path(raw).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    certificate = transport.string("certificate", "localhost")
    try:
        check_host_name(certificate)
    except CertificateError as exc:
        raise ConfigError(f"{cfg.source}: key 'transport.certificate': {exc}") from None
    return security, str(path.resolve()), certificate
