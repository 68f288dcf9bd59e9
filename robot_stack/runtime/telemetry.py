"""Per-tick timing rows buffered in numpy and shipped in batches (never one call per scalar).

A node's runner appends one row per tick into a preallocated matrix; a batch is the
filled rows plus cumulative counters, encoded as a small JSON header followed by the
raw float64 matrix, and sent to the recorder (over Zenoh from a process, or directly
in-process).

A batch may also carry display frames: named float64 arrays a node hands over at the
recording's display rate (`NodeRunner.set_display`), e.g. the robot's state for a 3D scene.
They follow the rows in the body, their names and shapes in the header; a batch without
frames encodes as before.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field

import numpy as np

_LEN = struct.Struct("<I")


@dataclass
class DisplayFrame:
    """What a node shows at one display instant: sim time t_s [s], wall_s [s since the common
    start] and named float64 arrays."""

    t_s: float
    wall_s: float
    fields: dict[str, np.ndarray]


@dataclass
class TelemetryBatch:
    """Rows of one node: `columns` names the columns of `rows` (n_rows, n_columns); counters are cumulative;
    `frames` the node's display frames since the previous batch."""

    node: str
    columns: list[str]
    rows: np.ndarray
    counters: dict[str, float]
    frames: list[DisplayFrame] = field(default_factory=list)

    def to_bytes(self) -> bytes:
        head = {"node": self.node, "columns": self.columns, "counters": self.counters,
                "n_rows": int(self.rows.shape[0])}
        parts = [np.ascontiguousarray(self.rows, dtype="<f8").tobytes()]
        if self.frames:
            head["frames"] = [{"t": f.t_s, "wall": f.wall_s,
                               "fields": [[k, list(np.shape(v))] for k, v in f.fields.items()]} for f in self.frames]
            parts += [np.ascontiguousarray(v, dtype="<f8").tobytes() for f in self.frames for v in f.fields.values()]
        header = json.dumps(head).encode()
        pad = (-(_LEN.size + len(header))) % 8
        header += b" " * pad
        return _LEN.pack(len(header)) + header + b"".join(parts)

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
            frame_heads = [(float(f["t"]), float(f["wall"]), [(str(k), tuple(int(d) for d in shape))
                                                               for k, shape in f["fields"]])
                           for f in header.get("frames", [])]
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"telemetry header unreadable: {exc}") from exc
        body = payload[_LEN.size + n:]
        n_frame_values = sum(int(np.prod(shape)) for _, _, fields in frame_heads for _, shape in fields)
        if len(body) != 8 * (n_rows * len(columns) + n_frame_values):
            raise ValueError("telemetry body size does not match its header")
        values = np.frombuffer(body, dtype="<f8")
        rows = values[:n_rows * len(columns)].reshape(n_rows, len(columns))
        frames, at = [], n_rows * len(columns)
        for t, wall, fields in frame_heads:
            arrays = {}
            for name, shape in fields:
                size = int(np.prod(shape))
                arrays[name] = values[at:at + size].reshape(shape)
                at += size
            frames.append(DisplayFrame(t, wall, arrays))
        return cls(str(header["node"]), columns, rows, dict(header["counters"]), frames)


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
        self.frames: list[DisplayFrame] = []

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
        """The filled rows and display frames as a batch (copied) and an empty buffer; None if
        nothing was filled."""
        if self.n == 0 and not self.frames:
            return None
        batch = TelemetryBatch(self.node, self.columns, self._rows[:self.n].copy(), dict(counters), self.frames)
        self.n = 0
        self.frames = []
        return batch
