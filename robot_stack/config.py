"""Configuration files: TOML, validated on load, every error naming its key.

Every number of a scenario, an experiment or a process set lives in a TOML file
under `configs/`. Code reads it through `Config`, which knows the file it came
from and the dotted path of each table, so a missing or ill-typed value is
reported as `configs/x.toml: key 'plant.rate_hz' ...` instead of a KeyError deep
in a loop. `--set a.b=VALUE` overrides go through `with_overrides`.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from pathlib import Path
from typing import Any, Iterable

_MISSING = object()


class ConfigError(ValueError):
    """A configuration problem; the message names the file and the key."""


class Config:
    """A read-only view of one TOML table, with the dotted path it sits at."""

    def __init__(self, data: dict, source: str = "<config>", path: str = "") -> None:
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: '{path or '<root>'}' must be a table")
        self._data = data
        self.source = source
        self.path = path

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
            raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
        return cls(data, source=str(p))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "Config":
        return cls(copy.deepcopy(data), source=source)

    def with_overrides(self, assignments: Iterable[str]) -> "Config":
        """A copy with `a.b.c=VALUE` assignments applied (VALUE parsed as a TOML value, else a string)."""
        data = copy.deepcopy(self._data)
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
        return Config(data, source=f"{self.source} (+ overrides)", path=self.path)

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
            return Config(dict(default or {}), self.source, self._key(key))
        value = self._data[key]
        if not isinstance(value, dict):
            raise ConfigError(f"{self._where(key)} must be a table")
        return Config(value, self.source, self._key(key))

    def number(self, key: str, default: Any = _MISSING, *, min: float | None = None,
               max: float | None = None, strict_min: bool = False) -> float:
        """A finite float at `key`, optionally bounded (`strict_min`: value > min)."""
        value = self.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{self._where(key)} must be a number, got {value!r}")
        value = float(value)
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
        out = [float(v) for v in value]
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


def _check_type(value: Any, expected: type | tuple, where: str) -> Any:
    if isinstance(value, bool) and expected in (int, float):
        raise ConfigError(f"{where} must be {expected.__name__}, got a boolean")
    if expected is float and isinstance(value, int):
        return float(value)
    if not isinstance(value, expected):
        name = expected.__name__ if isinstance(expected, type) else " or ".join(t.__name__ for t in expected)
        raise ConfigError(f"{where} must be {name}, got {value!r}")
    return value


def repo_configs_dir() -> Path:
    """The `configs/` folder of this checkout (next to the package)."""
    return Path(__file__).resolve().parent.parent / "configs"
