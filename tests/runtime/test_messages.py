"""Message encode/decode: exact round trip, zero-copy views, and rejection of bad payloads."""

import numpy as np
import pytest

from robot_stack.runtime.messages import (ANY, MalformedMessage, Schema, UnknownVersion, WrongSchema, decode,
                                          encode, peek_header)

PLAN = Schema("test/plan", 2, {"t0": (1,), "x_ref": (ANY, 4), "K": (1, 4), "scalar": ()})


def _data(rng, n=7):
    return {"t0": np.array([0.25]), "x_ref": rng.standard_normal((n, 4)), "K": rng.standard_normal((1, 4)),
            "scalar": np.array(3.5)}


def test_round_trip_is_bit_exact_with_header():
    rng = np.random.default_rng(0)
    data = _data(rng)
    data["x_ref"][2, 1] = np.nan  # payload values are carried as they are, NaN included
    payload = encode(PLAN, 123456789, 1.5e-3, 42.125, data)
    msg = decode(PLAN, payload)
    assert msg.seq == 123456789 and msg.stamp_s == 1.5e-3 and msg.wall_stamp_s == 42.125
    assert msg.schema == PLAN
    for k, v in data.items():
        assert msg[k].shape == np.shape(v)
        assert np.array_equal(msg[k], v, equal_nan=True)
        assert msg[k].tobytes() == np.asarray(v, dtype=float).tobytes()
    assert peek_header(payload)[:3] == (2, PLAN.name_hash, 123456789)


def test_free_length_fields_and_non_contiguous_input():
    rng = np.random.default_rng(1)
    for n in (0, 1, 50):
        data = _data(rng, n)
        data["K"] = np.asfortranarray(rng.standard_normal((4, 1))).T  # a (1, 4) non-C-contiguous view
        msg = decode(PLAN, encode(PLAN, n, 0.0, 0.0, data))
        assert msg["x_ref"].shape == (n, 4)
        assert np.array_equal(msg["K"], data["K"])


def test_decode_does_not_copy_and_views_are_read_only():
    payload = encode(PLAN, 1, 0.0, 0.0, _data(np.random.default_rng(2)))
    assert isinstance(payload, bytearray)  # Zenoh's put takes it as is
    msg = decode(PLAN, payload)
    arr = msg["x_ref"]
    assert not arr.flags.writeable
    with pytest.raises(ValueError):
        arr[0, 0] = 1.0
    # The decoded array is a view of the payload: changing the buffer changes what the message shows.
    offset = bytes(payload).index(np.float64(arr[0, 0]).tobytes())
    payload[offset:offset + 8] = np.float64(123.25).tobytes()
    assert arr[0, 0] == 123.25
    assert decode(PLAN, bytes(payload))["x_ref"][0, 0] == 123.25  # bytes payloads decode the same


def test_wrong_version_wrong_schema_and_garbage_are_rejected():
    data = _data(np.random.default_rng(3))
    v1 = Schema("test/plan", 1, PLAN.fields)
    other = Schema("test/other", 2, PLAN.fields)
    payload = encode(PLAN, 1, 0.0, 0.0, data)
    with pytest.raises(UnknownVersion, match="version 2"):
        decode(v1, payload)
    with pytest.raises(WrongSchema):
        decode(other, payload)
    with pytest.raises(MalformedMessage, match="shorter"):
        decode(PLAN, b"abc")
    with pytest.raises(MalformedMessage, match="magic"):
        decode(PLAN, b"X" * 64)
    with pytest.raises(MalformedMessage):
        decode(PLAN, payload[:-3])
    with pytest.raises(MalformedMessage, match="trailing"):
        decode(PLAN, payload + b"\0" * 8)
    short_k = Schema("test/plan", 2, {"t0": (1,), "x_ref": (ANY, 4), "K": (1, 3), "scalar": ()})
    with pytest.raises(MalformedMessage, match="'K'"):
        decode(short_k, payload)


def test_encode_checks_fields_and_shapes():
    data = _data(np.random.default_rng(4))
    with pytest.raises(ValueError, match="'K'"):
        encode(PLAN, 0, 0.0, 0.0, {**data, "K": np.zeros((2, 4))})
    with pytest.raises(ValueError, match="do not match"):
        encode(PLAN, 0, 0.0, 0.0, {k: v for k, v in data.items() if k != "t0"})
    with pytest.raises(ValueError, match="version"):
        Schema("x", 0, {"a": (1,)})


def test_cached_layouts_decode_and_reject_exactly_as_the_first_time():
    """encode / decode reuse validated layouts; payloads of a cached size with other field
    headers (same size, other shapes; corrupted dims) are still decoded or rejected by the checks."""
    two = Schema("test/two", 1, {"a": (ANY,), "b": (ANY,)})
    p23 = encode(two, 1, 0.0, 0.0, {"a": np.arange(2.0), "b": np.arange(3.0)})
    p32 = encode(two, 2, 0.0, 0.0, {"a": np.arange(3.0), "b": np.arange(2.0)})
    assert len(p23) == len(p32)
    for _ in range(2):   # the second round goes through the cached layouts
        m23, m32 = decode(two, p23), decode(two, p32)
        assert m23["a"].shape == (2,) and m23["b"].tolist() == [0.0, 1.0, 2.0]
        assert m32["a"].shape == (3,) and m32["b"].tolist() == [0.0, 1.0]
    bad = bytearray(p23)
    bad[48:56] = np.uint64(5).tobytes()   # field a claims 5 elements: b would run past the end
    with pytest.raises(MalformedMessage):
        decode(two, bytes(bad))
    data = _data(np.random.default_rng(5))
    payload = encode(PLAN, 7, 0.5, 1.0, data)
    first, again = decode(PLAN, payload), decode(PLAN, payload)
    for k in data:
        assert first[k].tobytes() == again[k].tobytes() and first[k].shape == again[k].shape
        assert not again[k].flags.writeable
    # more shape signatures than the caches keep: all still round-trip
    for n in range(40):
        assert decode(PLAN, encode(PLAN, n, 0.0, 0.0, _data(np.random.default_rng(n), n)))["x_ref"].shape == (n, 4)
    # a bad shape is rejected also once a valid signature of the same schema is cached
    with pytest.raises(ValueError, match="'K'"):
        encode(PLAN, 0, 0.0, 0.0, {**data, "K": np.zeros((2, 4))})
