"""Bad configs, generated: the committed launch, scenario and task configs, each mutated in one
place (a required key dropped, a value of another type, an unknown key, a zero or negative rate
or period, a duplicate or dangling topic, a topic that is no valid key), written to a file and
loaded. Every one is a ConfigError naming the file and the key, raised by the parser (before
any process starts), never another exception.

The examples are derandomized (the same ones on every run) and bounded: these tests take a
few seconds in all."""

from __future__ import annotations

import copy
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


@st.composite
def element_mutation(draw, candidates: list[tuple[Path_, Any]]):
    """(path of a list, its copy with one entry (or one entry of a row) of another kind)."""
    path, value = draw(st.sampled_from(candidates))
    value = copy.deepcopy(value)
    i = draw(st.integers(0, len(value) - 1))
    if isinstance(value[i], list) and value[i]:
        j = draw(st.integers(0, len(value[i]) - 1))
        value[i][j] = draw(other_kind(value[i][j]))
    else:
        value[i] = draw(other_kind(value[i]))
    return path, value


def lists_of_values(paths: list[tuple[Path_, Any]]) -> list[tuple[Path_, Any]]:
    return [(p, v) for p, v in paths if isinstance(v, list) and v and not any(isinstance(x, dict) for x in v)]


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
             "process", "inputs", "outputs", "params", "budget", "on_failure", "restart"}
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
    what = draw(st.sampled_from(["drop", "type", "element", "unknown", "rate", "duplicate", "dangling", "bad_topic"]))
    if what == "drop":
        path = draw(st.sampled_from(launch_required(data)))
        return file, mutated(data, path, drop), [dotted(path)]
    if what == "type":
        path, value = draw(st.sampled_from(paths))
        return file, mutated(data, path, replace(draw(other_kind(value)))), [dotted(path)]
    if what == "element":
        path, value = draw(element_mutation(lists_of_values(paths)))
        return file, mutated(data, path, replace(value)), [dotted(path)]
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


# -- scenario configs ------------------------------------------------------------------------------

def _scenario_settings() -> dict[str, type]:
    from robot_stack.scenarios.b1_z1_door.door_settings import DoorScenarioSettings
    from robot_stack.scenarios.b1_z1_load.load_settings import LoadScenarioSettings
    from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings

    return {"b1_z1_door": DoorScenarioSettings, "b1_z1_load": LoadScenarioSettings, "ballbot": BallbotScenarioSettings}


SCENARIO_SETTINGS = _scenario_settings()
QP_OPTION_TABLES = ("hpipm", "proxqp", "ipopt", "sqpmethod")


def _solver_keys() -> tuple[frozenset[str], frozenset[str]]:
    from robot_stack.codegen import CodegenOptions
    from robot_stack.mpc import SolverOptions

    return (frozenset(f.name for f in dataclasses.fields(SolverOptions)),
            frozenset(f.name for f in dataclasses.fields(CodegenOptions)))


SOLVER_KEYS, CODEGEN_KEYS = _solver_keys()
SCALAR_TYPES = (float, int, str, bool)


@dataclasses.dataclass(frozen=True)
class Slot:
    """What a settings class says about one key of a scenario file."""

    tp: Any                  # its type (X of `X | None`)
    required: bool
    meta: dict
    table_keys: frozenset[str] | None = None   # a table's keys (None: any key; not a table)


def _slot(cls: type, path: Path_) -> Slot | None:
    """The settings slot at `path` below the settings class `cls` (None: inside a raw table)."""
    from robot_stack.config import _strip_optional

    slot = Slot(cls, True, {}, frozenset(f.name for f in dataclasses.fields(cls)))
    for part in path:
        tp = slot.tp
        if not (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
            if typing.get_origin(tp) is dict and part in (slot.table_keys or ()):
                return Slot(Any, False, {})   # an entry of a dict field with its keys given
            return None
        hints = typing.get_type_hints(tp)
        fields = {f.name: f for f in dataclasses.fields(tp) if f.init}
        f = fields.get(part)
        if f is None or f.metadata.get("rest"):
            rest = next((g for g in fields.values() if g.metadata.get("rest")), None)
            if rest is None:
                return None
            inner = typing.get_args(_strip_optional(hints[rest.name]))[1]
            required, meta, inner = False, {k: v for k, v in rest.metadata.items() if k != "rest"}, _strip_optional(inner)
        else:
            inner = _strip_optional(hints[f.name])
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            meta = dict(f.metadata)
        keys = None
        if isinstance(inner, type) and dataclasses.is_dataclass(inner):
            if not any(g.metadata.get("rest") for g in dataclasses.fields(inner)):
                keys = frozenset(g.name for g in dataclasses.fields(inner))
        elif typing.get_origin(inner) is dict and "keys" in meta:
            allowed = meta["keys"]
            keys = frozenset(allowed() if callable(allowed) else allowed)
        slot = Slot(inner, required, meta, keys)
    return slot


def _typed(tp: Any) -> bool:
    """A value type the settings reader checks itself (scalars, lists of them, tables)."""
    if tp in SCALAR_TYPES or (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
        return True
    origin = typing.get_origin(tp)
    return origin in (list, tuple) and all(a is Ellipsis or _typed(a) for a in typing.get_args(tp))


@st.composite
def scenario_mutations(draw):
    file = draw(st.sampled_from(SCENARIO_FILES))
    cls = SCENARIO_SETTINGS[file.stem]
    data = _read(file)
    slots = [(p, v, _slot(cls, p)) for p, v in walk(data)]
    slots = [(p, v, sl) for p, v, sl in slots if sl is not None]
    # [solver] is a raw table that SolverOptions checks (its QP solvers' own option tables pass through)
    solver = [(p, v) for p, v in walk(data) if p[0] == "solver" and len(p) > 1 and p[1] not in QP_OPTION_TABLES]
    what = draw(st.sampled_from(["drop", "type", "element", "unknown", "rate"]))
    if what == "drop":
        path = draw(st.sampled_from([p for p, v, sl in slots if sl.required]))
        return file, mutated(data, path, drop), [dotted(path)]
    if what == "type":
        path, value = draw(st.sampled_from([(p, v) for p, v, sl in slots if _typed(sl.tp)] + solver))
        return file, mutated(data, path, replace(draw(other_kind(value)))), [dotted(path)]
    if what == "element":
        path, value = draw(element_mutation(lists_of_values([(p, v) for p, v, sl in slots if _typed(sl.tp)] + solver)))
        return file, mutated(data, path, replace(value)), [dotted(path)]
    if what == "unknown":
        tables = [((), frozenset(f.name for f in dataclasses.fields(cls)))]
        tables += [(p, sl.table_keys) for p, v, sl in slots if isinstance(v, dict) and sl.table_keys is not None]
        tables += [(("solver",), SOLVER_KEYS)] + ([(("solver", "codegen"), CODEGEN_KEYS)] if "codegen" in data["solver"] else [])
        table, known = draw(st.sampled_from(tables))
        key = draw(names_not_in(set(known) | set(get(data, table))))
        value = draw(st.one_of(SCALARS["number"], SCALARS["str"], SCALARS["bool"]))
        return file, mutated(data, table + (key,), replace(value)), [dotted(table + (key,))]
    numbers = [(p, sl) for p, v, sl in slots if sl.tp in (float, int) and kind(v) == "number"
               and (sl.meta.get("positive") or sl.meta.get("min") is not None or str(p[-1]).endswith("_hz"))]
    path, sl = draw(st.sampled_from(numbers))
    zero_ok = not (sl.meta.get("positive") or str(path[-1]).endswith("_hz")) and (sl.meta.get("min") or 0) <= 0
    low = sl.meta.get("min") if sl.meta.get("min") is not None and sl.meta["min"] > 0 else 0
    bad = draw(st.one_of(st.integers(-10**6, low - 1), st.just(0) if not zero_ok else st.nothing(),
                         st.floats(-1e9, -1e-9) if sl.tp is float else st.nothing()))
    return file, mutated(data, path, replace(bad)), [dotted(path)]


def test_the_committed_scenario_configs_load():
    for f in SCENARIO_FILES:
        SCENARIO_SETTINGS[f.stem].load(path=f)


@settings(PROPERTY, max_examples=100)
@given(case=scenario_mutations())
def test_a_bad_scenario_config_is_a_config_error_naming_the_file_and_the_key(workdir, case):
    file, data, keys = case
    loads_to_config_error(lambda p: SCENARIO_SETTINGS[file.stem].load(path=p), data, workdir / file.name, *keys)


# -- task configs ----------------------------------------------------------------------------------

def _task(path: Path) -> None:
    """What a plant node does with its task when it is built (in preflight): every table read."""
    from sim_bridge.plant import Plant
    from sim_bridge.tasks import load_task_file

    Plant(load_task_file(path))


def _resolved_task(file: Path) -> dict:
    """The task file with its `extends` merged in (a file that stands alone)."""
    from sim_bridge.tasks import load_task

    return load_task(file.stem).config.to_dict()


TASKS = {f: _resolved_task(f) for f in TASK_FILES}
TASK_TABLE_KEYS = {"scene", "seed", "extends", "scene_overrides", "disturbances", "noise", "plant", "rate_hz",
                   "type", "value", "amplitude", "frequency", "height_offset", "exp_gain", "exponent", "rate",
                   "duration", "force", "lever", "direction", "shape", "start_time"}
TASK_POSITIVE = {"rate_hz", "rate", "lever"}


def _task_paths(data: dict) -> list[tuple[Path_, Any]]:
    """Every key of a resolved task but the ballbot's model perturbation (robot_stack.models checks it)."""
    return [(p, v) for p, v in walk(data) if p[:2] != ("scene_overrides", "perturbation")]


@st.composite
def task_mutations(draw):
    file = draw(st.sampled_from(TASK_FILES))
    data = TASKS[file]
    paths = _task_paths(data)
    lists = lists_of_values(paths)
    what = draw(st.sampled_from(["drop", "type", "unknown", "rate", "extends", "scene"] + (["element"] if lists else [])))
    if what == "drop":
        required = [("scene",), ("seed",), ("plant",), ("plant", "rate_hz"), ("noise",)]
        required += [p for p, v in paths if p[0] == "noise" and len(p) == 2]
        required += [p for p, v in paths if p[0] == "disturbances" and len(p) == 3 and p[2] != "height_offset"]
        path = draw(st.sampled_from(required))
        return file, mutated(data, path, drop), [dotted(path)]
    if what == "type":
        path, value = draw(st.sampled_from(paths))
        return file, mutated(data, path, replace(draw(other_kind(value)))), [(dotted(path), dotted(path[:1]))]
    if what == "element":
        path, value = draw(element_mutation(lists))
        return file, mutated(data, path, replace(value)), [dotted(path)]
    if what == "unknown":
        tables = [(), ("plant",), ("noise",)] + [p for p, v in paths if isinstance(v, dict) and p[0] != "noise"]
        table = draw(st.sampled_from(tables))
        key = draw(names_not_in(TASK_TABLE_KEYS | set(get(data, table))))
        value = draw(st.one_of(SCALARS["number"], SCALARS["str"], SCALARS["bool"]))
        return file, mutated(data, table + (key,), replace(value)), [dotted(table + (key,))]
    if what == "rate":
        keys = [p for p, v in paths if isinstance(p[-1], str) and p[-1] in TASK_POSITIVE | {"seed"}]
        path = draw(st.sampled_from(keys))
        bad = draw(st.one_of(st.integers(-10**6, -1), st.floats(-1e9, -1e-9) if path[-1] != "seed" else st.nothing(),
                             st.just(0) if path[-1] != "seed" else st.nothing()))
        return file, mutated(data, path, replace(bad)), [dotted(path)]
    if what == "extends":
        parent = draw(st.one_of(names_not_in({f.stem for f in TASK_FILES}), SCALARS["number"], st.just(file.stem)))
        return file, {"extends": parent, **data}, ["extends"]
    scene = draw(st.one_of(names_not_in({"b1_z1", "b1_z1_load", "b1_z1_door", "ballbot"}), st.just("")))
    return file, {**data, "scene": scene}, ["scene"]


def test_the_committed_task_configs_build_their_plants(workdir):
    for f in TASK_FILES:
        (workdir / f.name).write_text(dumps(TASKS[f]), encoding="utf-8")
        _task(workdir / f.name)


@settings(PROPERTY, max_examples=150)
@given(case=task_mutations())
def test_a_bad_task_config_is_a_config_error_naming_the_file_and_the_key(workdir, case):
    file, data, keys = case
    loads_to_config_error(_task, data, workdir / file.name, *keys)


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


@pytest.mark.parametrize("task, edit, key", [
    ("load_sin_w2", lambda d: d.__setitem__("sede", 1), "sede"),                                  # was accepted
    ("load_sin_w2", lambda d: d["plant"].__setitem__("rate", 500.0), "plant.rate"),               # was accepted
    ("load_sin_w2", lambda d: d["disturbances"][0].__setitem__("amplitdue", 1.0),
     "disturbances[0].amplitdue"),                                                                # was accepted
    ("door_human", lambda d: d["disturbances"][0].__setitem__("levr", 1.0), "disturbances[0].levr"),  # was accepted
    ("door_human", lambda d: d["scene_overrides"]["door"].__setitem__("damping", "high"),
     "scene_overrides.door.damping"),                                           # named the scene file, not the task
    ("door_human", lambda d: d["scene_overrides"]["door"].__setitem__("dampng", 1.0),
     "scene_overrides.door.dampng"),                                            # named the scene file, not the task
    ("door_human", lambda d: d["scene_overrides"]["door"].__setitem__("angle_range", [0.0]),
     "scene_overrides.door.angle_range"),
    ("load_sin_w2", lambda d: d.__setitem__("extends", "nope"), "extends"),    # named neither the file nor the key
    ("load_sin_w2", lambda d: d["noise"].__setitem__("lidar", 0.1), "noise.lidar"),               # named no key
    ("load_sin_w2", lambda d: d["noise"].pop("object_q"), "noise.object_q"),                      # named no key
])
def test_task_config_regressions(workdir, task, edit, key):
    data = copy.deepcopy(TASKS[CONFIGS / "tasks" / f"{task}.toml"])
    edit(data)
    loads_to_config_error(_task, data, workdir / f"{task}.toml", key)


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["ocp"].__setitem__("T_s", 10**400), "ocp.T_s"),                             # was an OverflowError
    (lambda d: d["cost"].__setitem__("q_base_pos", [1.0, 10**400, 1.0]), "cost.q_base_pos"),  # was an OverflowError
])
def test_scenario_config_regressions(workdir, edit, key):
    file = CONFIGS / "scenarios" / "b1_z1_load.toml"
    data = _read(file)
    edit(data)
    loads_to_config_error(lambda p: SCENARIO_SETTINGS["b1_z1_load"].load(path=p), data, workdir / file.name, key)


def test_a_key_given_twice_is_a_config_error_quoting_its_line(workdir):
    path = workdir / "twice.toml"
    path.write_text('[launch]\nname = "a"\nduration_s = 1.0\nduration_s = 2.0\n', encoding="utf-8")
    with pytest.raises(ConfigError, match=rf"{path}: not valid TOML: .*line 4.*'duration_s = 2.0'"):
        load_launch_config(path)
