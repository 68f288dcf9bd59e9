"""The runtime: nodes, messages, Zenoh transport, clocks, the launcher and Rerun recordings.

Knows nothing of robots. A process set is a launch TOML (see `launch_config`) naming each
node's class, rate, phase, CPUs, ports (input topics with a staleness bound, output topics),
params and budgets. The same node objects run three ways:

- `lockstep` — one process, simulated time, deterministic (`lockstep.run_lockstep`);
- `realtime` — one OS process per node, each at its rate on the wall clock, SCHED_FIFO and
  pinned where permitted (`launcher.launch`, `node_process`);
- `distributed-lockstep` — one process per node, ticked one at a time by the launcher on
  simulated time: bit-identical to `lockstep`, only slower.

Node interface (`node`): a class with `INPUTS` / `OUTPUTS` (port -> `Schema`), optional
`STAMP_FROM` (the input whose stamp its outputs carry), `__init__(params: Config, rng,
rate_hz)`, `step(t, inputs) -> {port: {field: array}}`, optional `scalars()` and `close()`.
Inputs hold only fresh messages (absent = never received or older than `max_age_s`: the
node's fallback). A robot scenario swaps in its own nodes by pointing `class` (and
`params`) at them in its launch config; the ports and schemas must agree, which the
config check verifies before any process starts.

Messages (`messages`): `Schema(name, version, fields)`, `encode(schema, seq, stamp_s,
wall_stamp_s, data) -> bytes`, `decode(schema, payload) -> Message` (zero-copy read-only
views; `MalformedMessage`, `WrongSchema`, `UnknownVersion` on bad input, counted per
input by the runner).

Recording (`recording`): the launcher is the only writer, so all processes land in one
`.rrd` (recording id = run id) without touching any control loop; `inspect_recording`
reads it back with `rerun.chunk.RrdReader` and judges it against the budgets stored in it.

CLI: `robot-stack launch`, `robot-stack inspect`, `robot-stack bench latency`;
`demo.run_demo()` for `robot-stack demo --process-set cartpole`.
"""
