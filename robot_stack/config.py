"""Configuration files: TOML, validated on load, every error naming its key.

Every number of a scenario, an experiment or a process set lives in a TOML file
under `configs/`. Code reads it through `Config`, which knows the file it came
from and the dotted path of each table, so a missing or ill-typed value is
reported as `configs/x.toml: key 'plant.rate_hz' ...` instead of a KeyError deep
in a loop. `--set a.b=VALUE` overrides go through `with_overrides`.

Typed settings: a frozen dataclass whose fields are named as a table's keys (defaults
and checks in `setting(...)` / `dataclasses.field(metadata=...)`) is filled from a table by
`read_settings`, once, when a program starts; a key the dataclass does not know, in the
file or in a `--set` override, is a ConfigError naming the file, the dotted key and the
keys it could have meant. `load_settings` reads a file with overrides that way.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import os
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Callable, Iterable, TypeVar

_MISSING = object()


class ConfigError(ValueError):
    """A configuration problem; the message names the file and the key."""


class Config:
    """A read-only view of one TOML table, with the dotted path it sits at."""

    def __init__(self, data: dict, source: str = "<config>", path: str = "",
                 overrides: tuple[str, ...] = ()) -> None:
        """`overrides`: the `KEY=VALUE` assignments applied to the file's data (as typed)."""
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: '{path or '<root>'}' must be a table")
        self._data = data
        self.source = source
        self.path = path
        self.overrides = tuple(overrides)

    # -- construction ---------------------------------------------------------
    @classmethod
    def load(cls, path: str | os.PathLike) -> "Config":
        """Read a TOML file; a clear ConfigError if it is missing or malformed."""
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        try:
            with p.open("rb") as f:
                data = tomllib.load(f)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}{_quoted_line(p, str(exc))}") from exc
        except UnicodeDecodeError as exc:   # TOML is UTF-8
            raise ConfigError(f"{p}: not valid TOML: not UTF-8 text ({exc})") from exc
        except OSError as exc:
            raise ConfigError(f"{p}: cannot be read: {exc}") from exc
        return cls(data, source=str(p))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "Config":
        return cls(copy.deepcopy(data), source=source)

    def with_overrides(self, assignments: Iterable[str]) -> "Config":
        """A copy with `a.b.c=VALUE` assignments applied (VALUE parsed as a TOML value, else a string)."""
        data = copy.deepcopy(self._data)
        assignments = list(assignments)
        for item in assignments:
            if "=" not in item:
                raise ConfigError(f"override {item!r} is not of the form KEY=VALUE")
            key, raw = item.split("=", 1)
            key = key.strip()
            if not key:
                raise ConfigError(f"override {item!r} has an empty key")
            value = parse_value(raw.strip())
            node = data
            parts = key.split(".")
            for part in parts[:-1]:
                nxt = node.setdefault(part, {})
                if not isinstance(nxt, dict):
                    raise ConfigError(f"override {item!r}: '{part}' is a value, not a table")
                node = nxt
            node[parts[-1]] = value
        applied = tuple(f"{self.path}.{a.strip()}" if self.path else a.strip() for a in assignments)
        return Config(data, source=f"{self.source} (+ overrides)", path=self.path,
                      overrides=self.overrides + applied)

    # -- access ---------------------------------------------------------------
    def _key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def _where(self, key: str) -> str:
        return f"{self.source}: key '{self._key(key)}'"

    def __contains__(self, key: str) -> bool:
        return key in self._data

    def keys(self) -> list[str]:
        return list(self._data.keys())

    def to_dict(self) -> dict:
        return copy.deepcopy(self._data)

    def get(self, key: str, default: Any = _MISSING, type: type | tuple | None = None) -> Any:
        """The value at `key` (a plain value or list); `default` if absent, else a ConfigError."""
        if key not in self._data:
            if default is _MISSING:
                raise ConfigError(f"{self._where(key)} is missing")
            return default
        value = self._data[key]
        if type is not None:
            value = _check_type(value, type, self._where(key))
        return value

    def table(self, key: str, default: Any = _MISSING) -> "Config":
        """The sub-table at `key` as a Config."""
        if key not in self._data:
            if default is _MISSING:
                raise ConfigError(f"{self._where(key)} is missing (a table is expected)")
            return Config(dict(default or {}), self.source, self._key(key), self.overrides)
        value = self._data[key]
        if not isinstance(value, dict):
            raise ConfigError(f"{self._where(key)} must be a table")
        return Config(value, self.source, self._key(key), self.overrides)

    def number(self, key: str, default: Any = _MISSING, *, min: float | None = None,
               max: float | None = None, strict_min: bool = False) -> float:
        """A finite float at `key`, optionally bounded (`strict_min`: value > min)."""
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{self._where(key)} must be a number, got {value!r}")
        value = _as_float(value, self._where(key))
        if not math.isfinite(value):
            raise ConfigError(f"{self._where(key)} must be finite, got {value}")
        if min is not None and (value <= min if strict_min else value < min):
            raise ConfigError(f"{self._where(key)} must be {'>' if strict_min else '>='} {min}, got {value}")
        if max is not None and value > max:
            raise ConfigError(f"{self._where(key)} must be <= {max}, got {value}")
        return value

    def positive(self, key: str, default: Any = _MISSING) -> float:
        """A number > 0 at `key`."""
        return self.number(key, default, min=0.0, strict_min=True)

    def integer(self, key: str, default: Any = _MISSING, *, min: int | None = None) -> int:
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self._where(key)} must be an integer, got {value!r}")
        if min is not None and value < min:
            raise ConfigError(f"{self._where(key)} must be >= {min}, got {value}")
        return int(value)

    def string(self, key: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None) -> str:
        value = self.get(key, default, type=str)
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise ConfigError(f"{self._where(key)} is {value!r}; expected one of {choices}")
        return value

    def vector(self, key: str, default: Any = _MISSING, *, length: int | None = None) -> list[float]:
        """A list of finite numbers at `key`, optionally of a given length."""
        value = self.get(key, default)
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ConfigError(f"{self._where(key)} must be a list of numbers, got {value!r}")
        if length is not None and len(value) != length:
            raise ConfigError(f"{self._where(key)} must have {length} entries, got {len(value)}")
        out = [_as_float(v, self._where(key)) for v in value]
        if not all(math.isfinite(v) for v in out):
            raise ConfigError(f"{self._where(key)} must contain finite numbers")
        return out

    def __repr__(self) -> str:
        return f"Config({self.source}, path={self.path!r}, keys={self.keys()})"


def parse_value(raw: str) -> Any:
    """Parse a command-line value as TOML (numbers, booleans, lists, quoted strings); else a bare string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _quoted_line(path: Path, message: str) -> str:
    """': "<text>"' of the line a TOML decoding error names (it gives the line, not the key)."""
    found = re.search(r"\(at line (\d+),", message)
    if not found:
        return ""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return ""
    n = int(found.group(1))
    return f": {lines[n - 1].strip()!r}" if 0 < n <= len(lines) else ""


def _as_float(value: int | float, where: str) -> float:
    """float(value); a ConfigError for an integer beyond the float range (TOML reads any)."""
    try:
        return float(value)
    except OverflowError:
        raise ConfigError(f"{where} must be finite, got an integer beyond the float range") from None


def _check_type(value: Any, expected: type | tuple, where: str) -> Any:
    if isinstance(value, bool) and expected in (int, float):
        raise ConfigError(f"{where} must be {expected.__name__}, got a boolean")
    if expected is float and isinstance(value, int):
        return _as_float(value, where)
    if not isinstance(value, expected):
        name = expected.__name__ if isinstance(expected, type) else " or ".join(t.__name__ for t in expected)
        raise ConfigError(f"{where} must be {name}, got {value!r}")
    return value


def repo_configs_dir() -> Path:
    """The `configs/` folder of this checkout (next to the package)."""
    return Path(__file__).resolve().parent.parent / "configs"


# -- typed settings -------------------------------------------------------------
#
# A settings class is a frozen dataclass, one field per key of its table, annotated with
# float, int, bool, str, tuple[X, ...] / list[X] / tuple[X, Y] (lists of those), dict[str, X],
# a nested settings dataclass (a sub-table), Config (a raw sub-table, for a library that
# reads it itself), Any, or any of these `| None` (with a default). Checks go in the field's
# metadata (most easily through `setting`); scalar checks apply to every number / string
# inside a list or dict. A `__post_init__` raising ValueError checks fields against each
# other (the message should name the keys).

T = TypeVar("T")

def setting(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING,
            positive: bool = False, min: float | None = None, max: float | None = None,
            choices: Iterable[str] | None = None, length: int | None = None, min_length: int | None = None,
            increasing: bool = False, keys: Iterable[str] | Callable[[], Iterable[str]] | None = None,
            check: Callable[[Any], str | None] | None = None, rest: bool = False) -> Any:
    """A dataclass field of a settings class, with its checks as metadata.

    positive: numbers > 0; min / max: numbers >= min, <= max (and integers); choices: the
    strings allowed; length / min_length: entries of a list (exactly / at least);
    increasing: a list's entries (or its rows' first entries) strictly increasing; keys:
    the keys a dict field may have (or a function giving them, called when a table is
    read: a library's option names imported only then); check(value) -> an error text or
    None (it may also raise ConfigError); rest: this dict field takes every key of the
    table that no other field names (its value type checks each).
    """
    meta = {"positive": positive, "min": min, "max": max, "choices": None if choices is None else tuple(choices),
            "length": length, "min_length": min_length, "increasing": increasing,
            "keys": None if keys is None or callable(keys) else tuple(keys), "check": check, "rest": rest}
    if callable(keys):
        meta["keys"] = keys
    meta = {k: v for k, v in meta.items() if v is not None and v is not False}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def read_settings(cls: type[T], table: Config) -> T:
    """The settings dataclass `cls` filled from `table`, every value checked.

    ConfigError (naming the file and the dotted key) for a key of the table that `cls`
    does not have (with the close matches among all keys of `cls`; an override's key as
    it was typed), a missing key without a default, a value of the wrong type or out of
    its range, or a failed `__post_init__` check.
    """
    return _SettingsReader(cls, table.path).read(cls, table)


def load_settings(cls: type[T], path: str | os.PathLike, overrides: Iterable[str] = ()) -> tuple[T, Config]:
    """(settings, Config) of the TOML file at `path` with `--set KEY=VALUE` overrides applied.

    The file is checked on its own first (so that its errors name the file alone), then
    with the overrides (an override's unknown key is named as typed, with suggestions).
    """
    cfg = Config.load(path)
    overrides = list(overrides)
    settings = read_settings(cls, cfg)
    if not overrides:
        return settings, cfg
    cfg = cfg.with_overrides(overrides)
    return read_settings(cls, cfg), cfg


def settings_keys(cls: type, prefix: str = "") -> list[str]:
    """Every dotted key (tables and values) that the settings class `cls` knows."""
    out: list[str] = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init or f.metadata.get("rest"):
            continue
        key = f"{prefix}{f.name}"
        out.append(key)
        inner = _strip_optional(hints[f.name])
        if dataclasses.is_dataclass(inner):
            out += settings_keys(inner, key + ".")
    return out


def close_matches(key: str, known: Iterable[str], n: int = 3) -> list[str]:
    """The dotted keys among `known` that `key` may have meant, best first.

    A candidate matches if its last part is close to `key`'s (a typo, or the key in another
    table) or the whole dotted key is (a typo in a table's name); case is ignored.
    """
    known = list(dict.fromkeys(known))
    typed = key.lower()
    leaf = typed.rsplit(".", 1)[-1]
    scored = []
    for cand in known:
        if cand == key:
            continue
        c = cand.lower()
        whole = difflib.SequenceMatcher(None, typed, c).ratio()
        last = difflib.SequenceMatcher(None, leaf, c.rsplit(".", 1)[-1]).ratio()
        if (last >= 0.8 and whole >= 0.5) or whole >= 0.8:
            scored.append((last + whole, cand))
    scored.sort(key=lambda sc: -sc[0])
    return [cand for score, cand in scored[:n] if score >= scored[0][0] - 0.3]


def check_keys(table: Config, known: Iterable[str]) -> None:
    """ConfigError (with close matches) if `table` has a key outside `known` (for a raw
    table that a library reads itself)."""
    known = list(known)
    for key in table.keys():
        if key not in known:
            raise ConfigError(_unknown_key_message(table, key, [table._key(k) for k in known],
                                                   f"keys of '{table.path or '<root>'}'"))


def _unknown_key_message(table: Config, key: str, known_paths: list[str], what: str) -> str:
    """'<file>: unknown key 'a.b' (from --set a.b=1); did you mean 'a.c'?'"""
    full = table._key(key)
    typed, origin = full, ""
    for item in table.overrides:
        name = item.split("=", 1)[0].strip()
        if name == full or name.startswith(full + "."):
            typed, origin = name, f" (from --set {item})"
            break
    matches = close_matches(typed, known_paths)
    if matches:
        hint = "did you mean " + " or ".join(f"'{m}'" for m in matches) + "?"
    else:
        local = [p for p in known_paths if (p.rsplit(".", 1)[0] if "." in p else "") == table.path]
        hint = f"{what}: {', '.join(dict.fromkeys(local or known_paths))}"
    return f"{table.source}: unknown key '{typed}'{origin}; {hint}"


def _strip_optional(tp: Any) -> Any:
    """X of `X | None`; tp itself otherwise."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


class _SettingsReader:
    """Reads one settings tree; knows its root class for the suggestions of unknown keys."""

    def __init__(self, root: type, root_path: str) -> None:
        self.known = settings_keys(root, f"{root_path}." if root_path else "")

    def read(self, cls: type, table: Config) -> Any:
        if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
            raise TypeError(f"{cls!r} is not a dataclass")
        hints = typing.get_type_hints(cls)
        fields = [f for f in dataclasses.fields(cls) if f.init]
        rest = next((f for f in fields if f.metadata.get("rest")), None)
        names = {f.name for f in fields if f is not rest}
        if rest is None:
            for key in table.keys():
                if key not in names:
                    local = [table._key(n) for n in sorted(names)]
                    raise ConfigError(_unknown_key_message(table, key, local + self.known,
                                                           f"keys of '{table.path or '<root>'}'"))
        values: dict[str, Any] = {}
        for f in fields:
            if f is rest:
                values[f.name] = self._rest(table, names, hints[f.name], f.metadata)
            elif f.name in table:
                values[f.name] = self._field(table, f.name, hints[f.name], f.metadata)
            elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{table._where(f.name)} is missing")
        try:
            return cls(**values)
        except ValueError as exc:
            if isinstance(exc, ConfigError):
                raise
            where = f" table '{table.path}':" if table.path else ""
            raise ConfigError(f"{table.source}:{where} {exc}") from exc

    def _rest(self, table: Config, names: set[str], tp: Any, meta: dict) -> dict:
        """The keys of `table` no field names, as the rest field's dict[str, X]."""
        value_tp = typing.get_args(_strip_optional(tp))[1]
        out = {}
        for key in table.keys():
            if key in names:
                continue
            if dataclasses.is_dataclass(_strip_optional(value_tp)) and not isinstance(table.get(key), dict):
                local = [table._key(n) for n in sorted(names)]
                raise ConfigError(_unknown_key_message(table, key, local + self.known, f"keys of '{table.path}'"))
            out[key] = self._field(table, key, value_tp, {k: v for k, v in meta.items() if k != "rest"})
        return out

    def _field(self, table: Config, key: str, tp: Any, meta: dict) -> Any:
        """One field's value; an override of this key is named in the error."""
        inner = _strip_optional(tp)
        if isinstance(inner, type) and dataclasses.is_dataclass(inner):
            return self.read(inner, table.table(key))
        try:
            return self._value(table, key, inner, meta)
        except ConfigError as exc:
            if "(from --set " in str(exc):
                raise
            full = table._key(key)
            for item in table.overrides:
                name = item.split("=", 1)[0].strip()
                if name == full or name.startswith(full + ".") or full.startswith(name + "."):
                    raise ConfigError(f"{exc} (from --set {item})") from exc
            raise

    def _value(self, table: Config, key: str, tp: Any, meta: dict) -> Any:
        """The value at `key` of `table` as type tp (scalar checks reuse Config's)."""
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if tp is Any:
            value = copy.deepcopy(table.get(key))
        elif isinstance(tp, type) and dataclasses.is_dataclass(tp):
            return self.read(tp, table.table(key))
        elif tp is Config:
            value = table.table(key)
        elif tp is bool:
            value = table.get(key, type=bool)
        elif tp is float:
            if meta.get("positive"):
                value = table.positive(key)
            else:
                value = table.number(key, min=meta.get("min"))
            if meta.get("max") is not None and value > meta["max"]:
                raise ConfigError(f"{table._where(key)} must be <= {meta['max']}, got {value}")
        elif tp is int:
            value = table.integer(key, min=1 if meta.get("positive") else meta.get("min"))
            if meta.get("max") is not None and value > meta["max"]:
                raise ConfigError(f"{table._where(key)} must be <= {meta['max']}, got {value}")
        elif tp is str:
            value = table.string(key, choices=meta.get("choices"))
        elif origin is dict or tp is dict:
            value = self._dict(table, key, args[1] if args else Any, meta)
        elif origin in (list, tuple) or tp in (list, tuple):
            value = self._sequence(table, key, tp, meta)
        else:
            raise TypeError(f"settings field '{table._key(key)}': unsupported type {tp!r}")
        check = meta.get("check")
        if check is not None:
            message = check(value)
            if message:
                raise ConfigError(f"{table._where(key)} {message}")
        return value

    def _dict(self, table: Config, key: str, value_tp: Any, meta: dict) -> dict:
        sub = table.table(key)
        allowed = meta.get("keys")
        if callable(allowed):
            allowed = tuple(allowed())
        out = {}
        for k in sub.keys():
            if allowed is not None and k not in allowed:
                raise ConfigError(_unknown_key_message(sub, k, [sub._key(a) for a in allowed],
                                                       f"keys of '{sub.path}'"))
            out[k] = self._element(sub, k, value_tp, meta)
        return out

    def _sequence(self, table: Config, key: str, tp: Any, meta: dict) -> list | tuple:
        origin = typing.get_origin(tp) or tp
        args = typing.get_args(tp)
        where = table._where(key)
        value = table.get(key, type=list)
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            element_types = list(args)            # tuple[X, Y]: one type per entry
            if len(value) != len(element_types):
                raise ConfigError(f"{where} must have {len(element_types)} entries, got {len(value)}")
        else:
            element_types = [args[0] if args else Any] * len(value)
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{where} must have {meta['length']} entries, got {len(value)}")
        if meta.get("min_length") is not None and len(value) < meta["min_length"]:
            raise ConfigError(f"{where} must have at least {meta['min_length']} entries, got {len(value)}")
        items = Config({f"{key}[{i}]": v for i, v in enumerate(value)}, table.source, table.path, table.overrides)
        out = [self._element(items, f"{key}[{i}]", et, meta) for i, et in enumerate(element_types)]
        if meta.get("increasing"):
            firsts = [o[0] if isinstance(o, (list, tuple)) else o for o in out]
            if any(b <= a for a, b in zip(firsts, firsts[1:])):
                what = "rows' first entries" if out and isinstance(out[0], (list, tuple)) else "entries"
                raise ConfigError(f"{where} must have strictly increasing {what}, got {value}")
        return tuple(out) if origin is tuple else out

    def _element(self, table: Config, key: str, tp: Any, meta: dict) -> Any:
        """A list entry or dict value: the scalar checks of `meta` apply, the list ones not."""
        inner = {k: v for k, v in meta.items() if k in ("positive", "min", "max", "choices")}
        return self._value(table, key, _strip_optional(tp), inner)
