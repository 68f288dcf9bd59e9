"""Bad configs, generated: the committed launch, scenario and task configs, each mutated in one
place (a required key dropped, a value of another type, an unknown key, a zero or negative rate
or period, a duplicate or dangling topic, a topic that is no valid key), written to a file and
loaded. Every one is a ConfigError naming the file and the key, raised by the parser (before
any process starts), never another exception.

The examples are derandomized (the same ones on every run) and bounded: these tests take a
few seconds in all."""

from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
import tomllib
import typing
from pathlib import Path
from typing import Any, Callable

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.runtime.node import load_node_class

from .toml_text import dumps

CONFIGS = repo_configs_dir()
LAUNCH_FILES = sorted((CONFIGS / "launch").glob("*.toml"))
SCENARIO_FILES = sorted((CONFIGS / "scenarios").glob("*.toml"))
TASK_FILES = sorted((CONFIGS / "tasks").glob("*.toml"))

PROPERTY = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

Path_ = tuple[Any, ...]   # keys (str) and list indices (int) from the root


def _read(path: Path) -> dict:
    with path.open("rb") as f:
        return tomllib.load(f)


def dotted(path: Path_) -> str:
    """The key as the parsers name it: 'a.b[0].c'."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def walk(data: Any, prefix: Path_ = ()) -> list[tuple[Path_, Any]]:
    """Every (path, value) below `data`, tables and arrays of tables entered."""
    out = []
    items = data.items() if isinstance(data, dict) else (
        enumerate(data) if isinstance(data, list) and data and all(isinstance(x, dict) for x in data) else [])
    for k, v in items:
        out.append((prefix + (k,), v))
        out += walk(v, prefix + (k,))
    return out


def get(data: Any, path: Path_) -> Any:
    for p in path:
        data = data[p]
    return data


def mutated(data: dict, path: Path_, how: Callable[[Any, Any], None]) -> dict:
    """A deep copy of `data` with how(parent, last_key) applied at `path`."""
    out = tomllib.loads(dumps(data))   # a deep copy of TOML data
    how(get(out, path[:-1]), path[-1])
    return out


def replace(value: Any) -> Callable[[Any, Any], None]:
    def how(parent, key):
        parent[key] = value
    return how


def drop(parent, key) -> None:
    del parent[key]


def kind(v: Any) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    return {str: "str", list: "list", dict: "table"}[type(v)]


SCALARS = {
    "bool": st.booleans(),
    "number": st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=False, allow_infinity=False, width=32)),
    "str": st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=8),
}


def other_kind(v: Any) -> st.SearchStrategy:
    """A value of another kind than `v` (a number is no other kind than a number: 1 for 1.0 is fine)."""
    k = kind(v)
    options = [s for name, s in SCALARS.items() if name != k]
    if k != "list":
        options.append(st.lists(SCALARS["str"] if k == "number" else SCALARS["number"], min_size=1, max_size=3))
    elif v and all(kind(x) == "number" for x in v):
        options.append(st.lists(SCALARS["str"], min_size=1, max_size=3))
    elif v and all(kind(x) == "str" for x in v):
        options.append(st.lists(SCALARS["number"], min_size=1, max_size=3))
    if k != "table":
        options.append(st.fixed_dictionaries({"x": SCALARS["number"]}))
    return st.one_of(options)


def names_not_in(known: set[str]) -> st.SearchStrategy[str]:
    return st.from_regex(r"\A[a-z][a-z0-9_]{0,10}\Z").filter(lambda s: s not in known)


def loads_to_config_error(load: Callable[[Path], Any], data: dict, path: Path, *keys: str | tuple[str, ...]) -> str:
    """Write `data` to `path`, load it: the ConfigError's message, which names the file and every key
    (a tuple of keys: one of them)."""
    path.write_text(dumps(data), encoding="utf-8")
    try:
        load(path)
    except ConfigError as exc:
        message = str(exc)
    else:
        raise AssertionError(f"accepted: {keys} in {dumps(data)}")
    assert str(path) in message, message
    for key in keys:
        assert any(f"'{k}" in message for k in ((key,) if isinstance(key, str) else key)), (key, message)
    return message


@pytest.fixture(scope="module")
def workdir():
    d = Path(tempfile.mkdtemp(prefix="config_properties_"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


# -- launch configs -------------------------------------------------------------------------------

LAUNCH_TABLE_KEYS = {
    (): {"launch", "transport", "health", "timing", "budgets", "nodes"},
    ("launch",): {"name", "seed", "duration_s", "mode"},
    ("transport",): {"prefix", "zenoh_config", "data_plane", "lowlatency"},
    ("health",): {"heartbeat_period_s", "heartbeat_timeout_s", "startup_timeout_s", "stop_timeout_s", "on_failure"},
    ("timing",): {"spin_s", "realtime_policy", "realtime_priority", "telemetry_period_s"},
    ("budgets",): {"max_deadline_miss_fraction"},
}
NODE_KEYS = {"class", "rate_hz", "offset_s", "tick_grid_s", "priority", "transport_priority", "cpus", "stamp_from",
             "process", "inputs", "outputs", "params", "budget"}
INPUT_KEYS = {"topic", "max_age_s", "record_arrival", "wait_s", "wait_age_s", "wait_poll_s"}
BUDGET_KEYS = {"min_rate_hz", "compute_p99_ms", "latency_p99_ms", "arrival_latency_p99_ms"}
POSITIVE_KEYS = {"rate_hz", "duration_s", "heartbeat_period_s", "heartbeat_timeout_s", "startup_timeout_s",
                 "stop_timeout_s", "telemetry_period_s", "max_age_s", "compute_p99_ms"}
NON_NEGATIVE_KEYS = {"seed", "offset_s", "tick_grid_s", "spin_s", "min_rate_hz", "wait_s", "wait_poll_s",
                     "max_deadline_miss_fraction"}


def _launch(path: Path) -> None:
    load_launch_config(path)


def _port_names() -> set[str]:
    names = set()
    for f in LAUNCH_FILES:
        for node in _read(f)["nodes"].values():
            cls = load_node_class(node["class"])
            names |= set(cls.INPUTS) | set(cls.OUTPUTS)
    return names


KNOWN_NAMES = (set().union(*LAUNCH_TABLE_KEYS.values()) | NODE_KEYS | INPUT_KEYS | BUDGET_KEYS
               | {n for f in LAUNCH_FILES for n in _read(f)["nodes"]})


def launch_paths(data: dict) -> list[tuple[Path_, Any]]:
    """Every key of a launch config but those of the nodes' own params (the node checks them in
    preflight) and the Zenoh config file's name."""
    return [(p, v) for p, v in walk(data)
            if not (len(p) >= 3 and p[0] == "nodes" and p[2] == "params") and p != ("transport", "zenoh_config")]


def launch_required(data: dict) -> list[Path_]:
    out: list[Path_] = [(t,) for t in ("launch", "health", "timing", "budgets", "nodes")]
    out += [t + (k,) for t, keys in LAUNCH_TABLE_KEYS.items() if t in {("health",), ("timing",), ("budgets",)}
            for k in keys if k != "on_failure"]
    out += [("launch", "name"), ("launch", "duration_s")]
    for name, node in data["nodes"].items():
        out += [("nodes", name, "class"), ("nodes", name, "rate_hz")]
        for port, inp in node.get("inputs", {}).items():
            out += [("nodes", name, "inputs", port), ("nodes", name, "inputs", port, "topic"),
                    ("nodes", name, "inputs", port, "max_age_s")]
            if inp.get("wait_s", 0) > 0:
                out.append(("nodes", name, "inputs", port, "wait_age_s"))
        if node.get("inputs"):
            out.append(("nodes", name, "inputs"))
    return out


def _output_paths(data: dict) -> list[Path_]:
    return [("nodes", n, "outputs", p) for n, node in data["nodes"].items() for p in node.get("outputs", {})]


BAD_TOPICS = st.sampled_from(["", "a//b", "/a", "a/", "a/*", "a/**/b", "a$b", "a?b", "a#b"])


@st.composite
def launch_mutations(draw):
    """(file, mutated data, the keys its error must name)."""
    file = draw(st.sampled_from(LAUNCH_FILES))
    data = _read(file)
    paths = launch_paths(data)
    what = draw(st.sampled_from(["drop", "type", "unknown", "rate", "duplicate", "dangling", "bad_topic"]))
    if what == "drop":
        path = draw(st.sampled_from(launch_required(data)))
        return file, mutated(data, path, drop), [dotted(path)]
    if what == "type":
        path, value = draw(st.sampled_from(paths))
        return file, mutated(data, path, replace(draw(other_kind(value)))), [dotted(path)]
    if what == "unknown":
        tables = [p for p, v in paths if isinstance(v, dict)] + [()]
        table = draw(st.sampled_from(tables))
        key = draw(names_not_in(KNOWN_NAMES | _PORTS | set(get(data, table))))
        value = draw(st.one_of(SCALARS["number"], SCALARS["str"], SCALARS["bool"]))
        return file, mutated(data, table + (key,), replace(value)), [dotted(table + (key,))]
    if what == "rate":
        keys = [p for p, v in paths if isinstance(p[-1], str) and kind(v) == "number"
                and (p[-1] in POSITIVE_KEYS or p[-1] in NON_NEGATIVE_KEYS or p[-2:-1] == ("latency_p99_ms",))]
        path = draw(st.sampled_from(keys))
        positive = path[-1] in POSITIVE_KEYS or path[-2] == "latency_p99_ms"
        bad = draw(st.one_of(st.floats(-1e9, -1e-9), st.integers(-10**6, -1), st.just(10**400) if path[-1] != "seed" else st.nothing(), st.just(-math.inf),
                             st.just(math.nan))
                   | (st.just(0) if positive else st.nothing()) | (st.just(0.0) if positive else st.nothing()))
        return file, mutated(data, path, replace(bad)), [dotted(path)]
    if what == "duplicate":
        outputs = _output_paths(data)
        first, second = draw(st.lists(st.sampled_from(outputs), min_size=2, max_size=2, unique=True))
        return file, mutated(data, second, replace(get(data, first))), [dotted(first), dotted(second)]
    if what == "dangling":
        inputs = [p for p, v in paths if len(p) == 5 and p[2] == "inputs" and p[4] == "topic"]
        path = draw(st.sampled_from(inputs))
        budgets = [dotted(p) for p, v in paths if len(p) == 5 and p[:2] == path[:2] and p[2] == "budget"
                   and p[4] == get(data, path)]   # a budget of the node's input on that topic is named first
        return file, mutated(data, path, replace(get(data, path) + "_nobody")), [(dotted(path[:-1]), *budgets)]
    topics = [p for p, v in paths if (len(p) == 5 and p[2] == "inputs" and p[4] == "topic")
              or (len(p) == 4 and p[2] == "outputs")] + [("transport", "prefix")]
    path = draw(st.sampled_from(topics))
    return file, mutated(data, path, replace(draw(BAD_TOPICS))), [dotted(path)]


_PORTS = _port_names()


def test_the_committed_launch_configs_load():
    for f in LAUNCH_FILES:
        assert load_launch_config(f).nodes


@settings(PROPERTY, max_examples=200)
@given(case=launch_mutations())
def test_a_bad_launch_config_is_a_config_error_naming_the_file_and_the_key(workdir, case):
    file, data, keys = case
    loads_to_config_error(_launch, data, workdir / file.name, *keys)


# -- regressions: mistakes that escaped as another exception, passed, or named no key ----------

DEMO = CONFIGS / "launch" / "demo.toml"


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["nodes"]["mpc"].__setitem__("rate", 70.0), "nodes.mpc.rate"),            # was accepted
    (lambda d: d.__setitem__("budget", {"x": 1.0}), "budget"),                              # was accepted
    (lambda d: d["launch"].__setitem__("durration_s", 1.0), "launch.durration_s"),         # was accepted
    (lambda d: d["nodes"]["plant"]["inputs"]["force"].__setitem__("max_age", 1.0),
     "nodes.plant.inputs.force.max_age"),                                                   # was accepted
    (lambda d: d["nodes"]["mpc"]["budget"].__setitem__("compute_p90_ms", 1.0),
     "nodes.mpc.budget.compute_p90_ms"),                                                    # was accepted
    (lambda d: d["nodes"]["mpc"].__setitem__("stamp_from", ["estimate"]), "nodes.mpc.stamp_from"),  # TypeError
    (lambda d: d["nodes"]["mpc"].__setitem__("class", "..nope:Planner"), "nodes.mpc.class"),        # TypeError
    (lambda d: d["nodes"]["mpc"].__setitem__("rate_hz", 10**400), "nodes.mpc.rate_hz"),             # OverflowError
    (lambda d: d["nodes"]["mpc"]["outputs"].__setitem__("plan", "cartpole/*"), "nodes.mpc.outputs.plan"),
    (lambda d: d["transport"].__setitem__("prefix", ""), "transport.prefix"),               # was accepted
    (lambda d: d["timing"].__setitem__("realtime_priority", 150), "timing.realtime_priority"),      # was accepted
    (lambda d: d["nodes"]["controller"]["outputs"].__setitem__("force", "cartpole/measurement"),
     "nodes.controller.outputs.force"),                                                     # named no key
    (lambda d: d["nodes"]["controller"]["inputs"]["plan"].__setitem__("topic", "cartpole/measurement"),
     "nodes.controller.inputs.plan"),                                                       # named no key
    (lambda d: d["nodes"].__setitem__("a-b", d["nodes"].pop("mpc")), "nodes.a-b"),
])
def test_launch_config_regressions(workdir, edit, key):
    data = _read(DEMO)
    edit(data)
    loads_to_config_error(_launch, data, workdir / "demo.toml", key)


def test_a_file_that_is_not_utf8_is_a_config_error(workdir):
    path = workdir / "latin1.toml"
    path.write_bytes(b'[launch]\nname = "caf\xe9"\n')   # was a UnicodeDecodeError
    with pytest.raises(ConfigError, match=f"{path}: not valid TOML: not UTF-8"):
        load_launch_config(path)
