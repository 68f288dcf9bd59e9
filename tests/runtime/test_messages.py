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
