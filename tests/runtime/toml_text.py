"""A small TOML writer for tests that write mutated configs to files (the standard library only reads TOML)."""

from __future__ import annotations

import math
from typing import Any


def _string(s: str) -> str:
    """A TOML basic string (control characters and DEL escaped, the rest as is)."""
    out = []
    for c in s:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _key(k: str) -> str:
    return _string(k)   # a quoted key: any string is a valid TOML key this way


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {v!r}")


def dumps(data: dict) -> str:
    """TOML text of `data` (tables as [headers], arrays of tables as inline arrays)."""
    lines: list[str] = []

    def table(d: dict, path: list[str]) -> None:
        if path:
            lines.append("[" + ".".join(_key(p) for p in path) + "]")
        subs = []
        for k, v in d.items():
            if isinstance(v, dict):
                subs.append((k, v))
            else:
                lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs:
            table(v, path + [k])

    table(data, [])
    return "\n".join(lines) + "\n"
