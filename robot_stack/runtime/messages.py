"""Typed, versioned messages: a schema, a header with sequence number and stamps, numpy payloads.

Wire format (little endian), version `WIRE_FORMAT`:

    header  : magic b"RSMG" | u16 wire format | u16 schema version | u32 crc32(schema name)
              | u32 field count | u64 seq | f64 stamp_s | f64 wall_stamp_s        (40 bytes)
    field   : u32 ndim | u32 reserved | u64 dims[ndim] | float64 data (C order)   (8-byte aligned)

`stamp_s` is the time of the *source data* this message derives from, on the clock
of the process set (simulated time in lockstep, seconds since the common start in
real time); `wall_stamp_s` is CLOCK_MONOTONIC when that source data was produced.
Decoding returns read-only numpy views into the received buffer (no copy).
A payload that is truncated, has the wrong magic, another schema or an unknown
version raises a `MessageError` subclass; subscribers count these and carry on.
A schema may name fields that must hold finite values (`finite`): a subscriber's runner
refuses a message with NaN or inf there (`nonfinite`; decode itself does not look).

Speed: the byte layout of a message (field headers, data offsets) depends only on its
schema and field shapes. `encode` and `decode` keep the layouts they have validated
(`_Layout`, up to `_MAX_LAYOUTS` per schema) and then fill, or compare as one array of
8-byte words, all field headers at once instead of field by field (for the 12-field b1_z1
sensor message about 4x faster than field by field). Both paths accept and reject exactly the same payloads.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

MAGIC = b"RSMG"
WIRE_FORMAT = 1
_HEADER = struct.Struct("<4sHHIIQdd")
_FIELD = struct.Struct("<II")
_DIM = struct.Struct("<Q")
_DTYPE = np.dtype("<f8")
ANY = -1  # a dimension of any length in a Schema field shape
_MAX_LAYOUTS = 32  # validated layouts kept per schema (free-length fields make more)


class MessageError(ValueError):
    """A payload that cannot be decoded as the expected message."""


class MalformedMessage(MessageError):
    """Truncated, wrong magic, wrong field layout or sizes."""


class WrongSchema(MessageError):
    """A valid message of another schema (name hash mismatch)."""


class UnknownVersion(MessageError):
    """A message of the expected schema but a version this subscriber does not know."""


@dataclass(frozen=True)
class Schema:
    """A message type: a name, a version and named float64 fields with shapes (ANY = free length)."""

    name: str
    version: int
    fields: Mapping[str, tuple[int, ...]]
    finite: tuple[str, ...] = ()   # fields whose values must be finite (NodeRunner.offer refuses others)
    name_hash: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("schema name must be non-empty")
        if not isinstance(self.version, int) or not 0 < self.version < 2**16:
            raise ValueError(f"schema {self.name!r}: version must be an integer in [1, 65535], got {self.version!r}")
        if not self.fields:
            raise ValueError(f"schema {self.name!r}: fields must be non-empty")
        for fname, shape in self.fields.items():
            if not all(isinstance(d, int) and (d >= 0 or d == ANY) for d in shape):
                raise ValueError(f"schema {self.name!r}: field {fname!r} has an invalid shape {shape!r}")
        object.__setattr__(self, "fields", dict(self.fields))
        unknown = [f for f in self.finite if f not in self.fields]
        if unknown:
            raise ValueError(f"schema {self.name!r}: finite names unknown fields {unknown}")
        object.__setattr__(self, "finite", tuple(self.finite))
        object.__setattr__(self, "name_hash", zlib.crc32(self.name.encode()))
        # validated layouts: by field shapes (encode) and by payload size (decode)
        object.__setattr__(self, "_by_shapes", {})
        object.__setattr__(self, "_by_size", {})

    @property
    def key(self) -> str:
        """`name/version`, as printed in errors and recordings."""
        return f"{self.name}/v{self.version}"

    def check(self, data: Mapping[str, np.ndarray]) -> None:
        """ValueError naming the field if `data` does not match this schema."""
        if set(data) != set(self.fields):
            raise ValueError(f"{self.key}: fields {sorted(data)} do not match schema fields {sorted(self.fields)}")
        for fname, shape in self.fields.items():
            arr = np.asarray(data[fname])
            if arr.ndim != len(shape) or any(d != ANY and d != n for d, n in zip(shape, arr.shape)):
                raise ValueError(f"{self.key}: field {fname!r} has shape {arr.shape}, schema says {shape}")


@dataclass(frozen=True)
class Message:
    """One decoded message: its schema, sequence number, source stamps and field arrays."""

    schema: Schema
    seq: int
    stamp_s: float
    wall_stamp_s: float
    data: Mapping[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]


class _Layout:
    """The bytes of one message shape signature: total size, a template with the field
    headers filled in (header fields zero), and per field (name, first float64 index, count, shape)."""

    __slots__ = ("size", "template", "slots", "header_spans", "word_index", "words")

    def __init__(self, schema: Schema, shapes: tuple[tuple[int, ...], ...]) -> None:
        self.slots = []
        self.header_spans = []   # (start, end) byte ranges of the field headers
        offset = _HEADER.size
        for fname, shape in zip(schema.fields, shapes):
            start = offset
            offset += _FIELD.size + _DIM.size * len(shape)
            self.header_spans.append((start, offset))
            count = math.prod(shape)
            self.slots.append((fname, offset // _DTYPE.itemsize, count, shape))
            offset += count * _DTYPE.itemsize
        self.size = offset
        template = bytearray(offset)
        for (start, _end), shape in zip(self.header_spans, shapes):
            _FIELD.pack_into(template, start, len(shape), 0)
            for i, d in enumerate(shape):
                _DIM.pack_into(template, start + _FIELD.size + i * _DIM.size, d)
        self.template = bytes(template)
        # the field headers as 8-byte words (every header and dim is one, 8-byte aligned)
        self.word_index = np.concatenate([np.arange(a // 8, b // 8) for a, b in self.header_spans]).astype(np.intp)
        self.words = np.frombuffer(self.template, dtype="<u8")[self.word_index].copy()

    def headers_match(self, payload) -> bool:
        """Whether payload's field headers are this layout's (payload of self.size bytes)."""
        return bool(np.array_equal(np.frombuffer(payload, dtype="<u8")[self.word_index], self.words))


def _remember(cache: dict, key, layout: _Layout) -> None:
    if len(cache) < _MAX_LAYOUTS:
        cache[key] = layout


def encode(schema: Schema, seq: int, stamp_s: float, wall_stamp_s: float,
           data: Mapping[str, np.ndarray], *, check: bool = True) -> bytearray:
    """The encoded message (each array copied once, into the buffer Zenoh sends); field names
    and shapes are validated (a shape signature once, then its layout is reused; `check=False`
    skips the field-name comparison)."""
    if check and data.keys() != schema.fields.keys():
        schema.check(data)   # raises, naming the fields
    try:
        arrays = [data[f] for f in schema.fields]
    except KeyError:
        schema.check(data)
        raise
    shapes = tuple(np.shape(a) for a in arrays)
    layout = schema._by_shapes.get(shapes)
    if layout is None:
        schema.check(data)
        layout = _Layout(schema, shapes)
        _remember(schema._by_shapes, shapes, layout)
    buffer = bytearray(layout.template)
    _HEADER.pack_into(buffer, 0, MAGIC, WIRE_FORMAT, schema.version, schema.name_hash,
                      len(schema.fields), seq, stamp_s, wall_stamp_s)
    view = np.frombuffer(buffer, dtype=_DTYPE)
    for (_, start, count, _), arr in zip(layout.slots, arrays):
        view[start:start + count] = np.ravel(arr)
    del view   # release the buffer export
    return buffer


def nonfinite(msg: Message) -> bool:
    """Whether a field its schema declares finite holds a NaN or an inf."""
    data = msg.data
    return any(not np.isfinite(data[f]).all() for f in msg.schema.finite)


def peek_header(payload: bytes | bytearray) -> tuple[int, int, int, float, float]:
    """(schema version, name hash, seq, stamp_s, wall_stamp_s) of a payload; MalformedMessage if unreadable."""
    if len(payload) < _HEADER.size:
        raise MalformedMessage(f"payload of {len(payload)} bytes is shorter than the {_HEADER.size}-byte header")
    magic, wire, version, name_hash, _n, seq, stamp, wall = _HEADER.unpack_from(payload, 0)
    if magic != MAGIC:
        raise MalformedMessage(f"bad magic {magic!r}")
    if wire != WIRE_FORMAT:
        raise UnknownVersion(f"wire format {wire} (this build reads {WIRE_FORMAT})")
    return version, name_hash, seq, stamp, wall


def decode(schema: Schema, payload: bytes | bytearray) -> Message:
    """Decode `payload` as a `schema` message; arrays are read-only views into `payload`."""
    if len(payload) < _HEADER.size:
        raise MalformedMessage(f"payload of {len(payload)} bytes is shorter than the {_HEADER.size}-byte header")
    magic, wire, version, name_hash, n_fields, seq, stamp, wall = _HEADER.unpack_from(payload, 0)
    if magic != MAGIC:
        raise MalformedMessage(f"bad magic {magic!r}")
    if wire != WIRE_FORMAT:
        raise UnknownVersion(f"wire format {wire} (this build reads {WIRE_FORMAT})")
    if name_hash != schema.name_hash:
        raise WrongSchema(f"payload is not a {schema.name!r} message (name hash {name_hash:#x})")
    if version != schema.version:
        raise UnknownVersion(f"{schema.name!r} version {version}; this subscriber reads version {schema.version}")
    if n_fields != len(schema.fields):
        raise MalformedMessage(f"{schema.key}: {n_fields} fields, schema has {len(schema.fields)}")
    size = len(payload)
    layout = schema._by_size.get(size)
    if layout is not None and layout.headers_match(payload):   # a layout decoded before: same checks passed
        flat = np.frombuffer(payload, dtype=_DTYPE)
        if flat.flags.writeable:
            flat.flags.writeable = False
        return Message(schema, seq, stamp, wall, {name: flat[start:start + count].reshape(shape)
                                                  for name, start, count, shape in layout.slots})
    offset = _HEADER.size
    data: dict[str, np.ndarray] = {}
    for fname, shape in schema.fields.items():
        if offset + _FIELD.size > size:
            raise MalformedMessage(f"{schema.key}: truncated before field {fname!r}")
        ndim, _ = _FIELD.unpack_from(payload, offset)
        offset += _FIELD.size
        if ndim != len(shape) or offset + _DIM.size * ndim > size:
            raise MalformedMessage(f"{schema.key}: field {fname!r} has {ndim} dims, schema says {len(shape)}")
        dims = struct.unpack_from(f"<{ndim}Q", payload, offset) if ndim else ()
        offset += _DIM.size * ndim
        if any(d != ANY and d != n for d, n in zip(shape, dims)):
            raise MalformedMessage(f"{schema.key}: field {fname!r} has shape {dims}, schema says {shape}")
        count = math.prod(dims)
        nbytes = count * _DTYPE.itemsize
        if offset + nbytes > size:
            raise MalformedMessage(f"{schema.key}: field {fname!r} truncated")
        view = np.frombuffer(payload, dtype=_DTYPE, count=count, offset=offset).reshape(dims)
        view.flags.writeable = False  # one payload may feed several in-process subscribers
        data[fname] = view
        offset += nbytes
    if offset != size:
        raise MalformedMessage(f"{schema.key}: {size - offset} trailing bytes")
    if size not in schema._by_size:
        _remember(schema._by_size, size, _Layout(schema, tuple(v.shape for v in data.values())))
    return Message(schema, seq, stamp, wall, data)

