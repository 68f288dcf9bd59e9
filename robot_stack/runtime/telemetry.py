"""Per-tick timing rows buffered in numpy and shipped in batches (never one call per scalar).

A node's runner appends one row per tick into a preallocated matrix; a batch is the
filled rows plus cumulative counters, encoded as a small JSON header followed by the
raw float64 matrix, and sent to the recorder (over Zenoh from a process, or directly
in-process).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass

import numpy as np

_LEN = struct.Struct("<I")


@dataclass
class TelemetryBatch:
    """Rows of one node: `columns` names the columns of `rows` (n_rows, n_columns); counters are cumulative."""

    node: str
    columns: list[str]
    rows: np.ndarray
    counters: dict[str, float]

    def to_bytes(self) -> bytes:
        header = json.dumps({"node": self.node, "columns": self.columns, "counters": self.counters,
                             "n_rows": int(self.rows.shape[0])}).encode()
        pad = (-(_LEN.size + len(header))) % 8
        header += b" " * pad
        return _LEN.pack(len(header)) + header + np.ascontiguousarray(self.rows, dtype="<f8").tobytes()

    @classmethod
    def from_bytes(cls, payload: bytes) -> "TelemetryBatch":
        """Decode; ValueError if the payload is not a telemetry batch."""
        if len(payload) < _LEN.size:
            raise ValueError("telemetry payload too short")
        (n,) = _LEN.unpack_from(payload, 0)
        try:
            header = json.loads(payload[_LEN.size:_LEN.size + n])
            columns = list(header["columns"])
            n_rows = int(header["n_rows"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"telemetry header unreadable: {exc}") from exc
        body = payload[_LEN.size + n:]
        if len(body) != 8 * n_rows * len(columns):
            raise ValueError("telemetry body size does not match its header")
        rows = np.frombuffer(body, dtype="<f8").reshape(n_rows, len(columns))
        return cls(str(header["node"]), columns, rows, dict(header["counters"]))


class TelemetryBuffer:
    """A fixed-capacity row buffer; `full()` tells the loop to ship a batch."""

    def __init__(self, node: str, columns: list[str], capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.node = node
        self.columns = list(columns)
        self.index = {c: i for i, c in enumerate(self.columns)}
        self._rows = np.full((capacity, len(columns)), np.nan)
        self.n = 0

    def row(self) -> np.ndarray:
        """The next row to fill (NaN-initialised); call `commit()` after filling it."""
        r = self._rows[self.n]
        r[:] = np.nan
        return r

    def commit(self) -> None:
        self.n += 1

    def full(self) -> bool:
        return self.n >= self._rows.shape[0]

    def take(self, counters: dict[str, float]) -> TelemetryBatch | None:
        """The filled rows as a batch (copied) and an empty buffer; None if nothing was filled."""
        if self.n == 0:
            return None
        batch = TelemetryBatch(self.node, self.columns, self._rows[:self.n].copy(), dict(counters))
        self.n = 0
        return batch
