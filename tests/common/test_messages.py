import math
import re
import struct
from typing import Annotated

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from common.messages import (
    Event,
    Goal,
    Grid,
    Message,
    MessageError,
    Odometry,
    OpenDoor,
    Path,
    Pose,
    PoseEstimate,
    Scan,
    Speak,
    Twist,
    _wire_array,
    array_to_wire,
    decode,
    encode,
    pack,
    unpack_map,
    validated,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
f32 = hnp.arrays(np.float32, 1000, elements=st.floats(0, 10, width=32))


@given(seq=st.integers(0, 2**40), stamp=finite, ranges=f32)
def test_scan_round_trip(seq, stamp, ranges):
    scan = Scan(
        seq=seq,
        stamp=stamp,
        angle_min=-2.0,
        angle_max=2.0,
        angle_increment=4 / 999,
        range_min=0.01,
        range_max=10.0,
        ranges=ranges,
    )
    back = decode(encode(scan), Scan)
    assert back.seq == seq and back.stamp == stamp
    np.testing.assert_array_equal(back.ranges, ranges)
    assert back.ranges.dtype == np.float32


def test_arrays_travel_as_dtype_shape_data_maps():
    raw = msgpack.unpackb(
        encode(Path(stamp=0.0, goal_id=1, points=np.zeros((3, 2)), fine=True, compression=1))
    )
    assert raw["points"] == {"dtype": "<f8", "shape": [3, 2], "data": bytes(48)}


@given(
    x=finite, y=finite, a=finite, stamp=finite, cov=hnp.arrays(np.float64, (3, 3), elements=finite)
)
def test_pose_messages_round_trip(x, y, a, stamp, cov):
    for message in (
        Pose(stamp=stamp, x=x, y=y, a=a),
        Odometry(seq=3, stamp=stamp, x=x, y=y, a=a),
        Twist(stamp=stamp, seq=7, vx=x, vy=y, va=a),
        Goal(stamp=stamp, id=2, x=x, y=y, a=a, kind="cabinet", cabinet=1),
    ):
        assert decode(encode(message), type(message)) == message
    estimate = PoseEstimate(stamp=stamp, x=x, y=y, a=a, cov=cov, status="tracking")
    np.testing.assert_array_equal(decode(encode(estimate), PoseEstimate).cov, cov)


@given(
    occupancy=hnp.arrays(
        np.uint8,
        hnp.array_shapes(min_dims=2, max_dims=2, max_side=20),
        elements=st.sampled_from([0, 37, 100, 255]),
    )
)
def test_grid_round_trip(occupancy):
    height, width = occupancy.shape
    grid = Grid(
        stamp=1.0,
        resolution=0.05,
        origin_x=-1.0,
        origin_y=2.0,
        width=width,
        height=height,
        occupancy=occupancy,
    )
    back = decode(encode(grid), Grid)
    np.testing.assert_array_equal(back.occupancy, occupancy)


@given(
    text=st.text(), data=st.dictionaries(st.text(), st.integers(-(2**63), 2**64 - 1) | st.text())
)
def test_free_text_messages_round_trip(text, data):
    assert (
        decode(encode(Event(stamp=1.0, kind="collision", text=text, data=data)), Event).data == data
    )
    assert decode(encode(Speak(text=text, stamp=2.0)), Speak).text == text


def test_open_door_accepts_the_empty_map():
    assert decode(msgpack.packb({}), OpenDoor).stamp is None


def _twist(**change):
    fields = {"stamp": 1.0, "seq": 4, "vx": 0.1, "vy": 0.0, "va": 0.0, **change}
    return msgpack.packb({k: v for k, v in fields.items() if v is not ...})


@pytest.mark.parametrize(
    ("payload", "expected"),
    [
        (b"\xc1", "not msgpack"),
        (msgpack.packb([1, 2]), "must be a map"),
        (_twist(vx=...), "vx: Field required"),
        (_twist(extra=1), "extra: Extra inputs are not permitted"),
        (_twist(vx=math.nan), "vx"),
        (_twist(va=math.inf), "va"),
        (_twist(vx="fast"), "vx"),
        (_twist(seq=1.5), "seq"),
    ],
)
def test_bad_twist_payloads_are_refused_with_one_line(payload, expected):
    with pytest.raises(MessageError) as err:
        decode(payload, Twist)
    assert expected in str(err.value) and "\n" not in str(err.value)


def _scan_with(ranges):
    return msgpack.packb(
        {
            "seq": 0,
            "stamp": 0.0,
            "angle_min": -2.0,
            "angle_max": 2.0,
            "angle_increment": 0.004,
            "range_min": 0.01,
            "range_max": 10.0,
            "ranges": ranges,
        }
    )


@pytest.mark.parametrize(
    ("ranges", "expected"),
    [
        ([1.0, 2.0], "dtype, shape, data"),
        ({"dtype": "<f8", "shape": [2], "data": bytes(16)}, "dtype must be '<f4'"),
        ({"dtype": "<f4", "shape": [3], "data": bytes(8)}, "must be 12 bytes"),
        ({"dtype": "<f4", "shape": [2, 1], "data": bytes(8)}, "shape must be N"),
        ({"dtype": "<f4", "shape": [1], "data": np.float32([np.nan]).tobytes()}, "finite"),
        ({"dtype": "<f4", "shape": [1 << 30], "data": b""}, "larger than allowed"),
    ],
)
def test_bad_arrays_are_refused(ranges, expected):
    with pytest.raises(MessageError, match="ranges") as err:
        decode(_scan_with(ranges), Scan)
    assert expected in str(err.value)


def unchecked_grid(width, height, occupancy):
    """A Grid built without validation (to send one the receiver must refuse)."""
    return Grid.model_construct(
        stamp=0.0, resolution=0.1, origin_x=0.0, origin_y=0.0,
        width=width, height=height, occupancy=occupancy,
    )  # fmt: skip


def test_grid_shape_and_values_are_checked():
    bad = unchecked_grid(3, 2, np.full((2, 3), 101, np.uint8))
    with pytest.raises(MessageError, match=r"0\.\.100 or 255"):
        decode(encode(bad), Grid)
    wrong = unchecked_grid(2, 2, np.zeros((2, 3), np.uint8))
    with pytest.raises(MessageError, match=r"\[height, width\]"):
        decode(encode(wrong), Grid)


def test_values_msgpack_cannot_hold_give_a_message_error():
    with pytest.raises(MessageError, match="cannot encode"):
        encode(Event(stamp=0.0, kind="x", text="", data={"n": 2**70}))


SAMPLES = [
    Scan(seq=1, stamp=0.1, angle_min=-2.0, angle_max=2.0, angle_increment=0.004,
         range_min=0.01, range_max=10.0, ranges=np.ones(1000, np.float32)),
    Odometry(seq=1, stamp=0.1, x=0.0, y=0.0, a=0.0),
    Pose(stamp=0.1, x=1.0, y=2.0, a=0.5),
    PoseEstimate(stamp=0.1, x=1.0, y=2.0, a=0.5, cov=np.eye(3), status="tracking"),
    Grid(stamp=0.1, resolution=0.05, origin_x=0.0, origin_y=0.0, width=3, height=2,
         occupancy=np.zeros((2, 3), np.uint8)),
    Goal(stamp=0.1, id=1, x=1.0, y=2.0, a=0.0, kind="cabinet", cabinet=0),
    Path(stamp=0.1, goal_id=1, points=np.zeros((2, 2)), fine=False, compression=2),
    Twist(stamp=0.1, seq=1, vx=0.1, vy=0.0, va=0.0),
    Event(stamp=0.1, kind="fault", text="x", data={}),
]  # fmt: skip
LEAVES = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
ANYTHING = st.recursive(
    LEAVES | st.binary(max_size=16),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4)
    ),
    max_leaves=12,
)


def decodes_or_refuses(payload, model):
    """Only a valid message or a ``MessageError``: nothing else may come out of a decoder, and
    what it lets in is a message of the contract that goes out and back unchanged."""
    try:
        message = decode(payload, model)
    except MessageError:
        return
    assert isinstance(message, model)
    again = encode(message)
    assert encode(decode(again, model)) == again


@given(st.binary(max_size=256), st.sampled_from(SAMPLES))
def test_random_bytes_never_raise_anything_but_a_message_error(payload, sample):
    decodes_or_refuses(payload, type(sample))


@given(st.sampled_from(SAMPLES), st.data())
def test_mangled_messages_never_raise_anything_but_a_message_error(sample, data):
    fields = msgpack.unpackb(encode(sample))
    key = data.draw(st.sampled_from(sorted(fields)))
    how = data.draw(st.sampled_from(["drop", "replace", "extra", "array"]))
    if how == "drop":
        del fields[key]
    elif how == "replace":
        fields[key] = data.draw(ANYTHING)
    elif how == "extra":
        fields[data.draw(st.text(max_size=6).filter(lambda k: k not in fields))] = 0
    else:  # a wire array with a random dtype, shape and data (huge shapes included)
        fields[key] = {
            "dtype": data.draw(st.sampled_from(["<f4", "<f8", "|u1", ">f4", "<i8", "x"])),
            "shape": data.draw(st.lists(st.integers(-1, 10**7), max_size=3)),
            "data": data.draw(st.binary(max_size=64)),
        }
    decodes_or_refuses(msgpack.packb(fields, use_bin_type=True), type(sample))


# ---------------------------------------------------------------------------------------------
# the wire format byte by byte (contract section 3): msgpack built by hand, with struct for the
# numbers (">d" is msgpack's float 64, "<f"/"<d" an array's little-endian data)


def holder(dtype, *shape):
    """A message with one array field, ``value``, of the contract's kinds: ranges ("<f4", N),
    cov ("<f8", 3x3), points ("<f8", Nx2), occupancy ("|u1", NxN). Built here, not at import
    as the module's own fields are, so that the test calls the array code itself."""

    class Holder(Message):
        value: Annotated[np.ndarray, *_wire_array(dtype, *shape)]

    return Holder


RANGES = ("<f4", None)
COV = ("<f8", 3, 3)
POINTS = ("<f8", None, 2)
OCCUPANCY = ("|u1", None, None)


def wire(dtype, shape, data):
    return msgpack.packb({"value": {"dtype": dtype, "shape": shape, "data": data}})


def test_a_pose_encodes_to_a_four_entry_map_of_float64s():
    # fixmap of 4 (0x84); each key a fixstr (0xa0 + length), each value a float 64 (0xcb,
    # big-endian), in the model's field order
    expected = b"\x84"
    for key, value in (("stamp", 0.5), ("x", 1.0), ("y", -2.0), ("a", 0.25)):
        expected += bytes([0xA0 + len(key)]) + key.encode() + b"\xcb" + struct.pack(">d", value)
    assert encode(Pose(stamp=0.5, x=1.0, y=-2.0, a=0.25)) == expected
    assert decode(expected, Pose) == Pose(stamp=0.5, x=1.0, y=-2.0, a=0.25)


def test_an_array_field_encodes_as_a_dtype_shape_data_map_with_binary_data():
    # {"value": {"dtype": "<f8", "shape": [1, 2], "data": bin 16}}: the data a msgpack bin
    # (0xc4, length 16) of the two float64s little-endian
    expected = (
        b"\x81\xa5value\x83\xa5dtype\xa3<f8\xa5shape\x92\x01\x02\xa4data\xc4\x10"
        + struct.pack("<2d", 1.0, 2.0)
    )
    model = holder(*POINTS)
    assert encode(model(value=np.array([[1.0, 2.0]]))) == expected
    np.testing.assert_array_equal(decode(expected, model).value, [[1.0, 2.0]])


def test_array_to_wire_makes_big_endian_and_fortran_order_arrays_little_endian_c_order():
    big = np.array([1.0, -2.0], dtype=">f8")
    assert array_to_wire(big) == {
        "dtype": "<f8",
        "shape": [2],
        "data": struct.pack("<2d", 1.0, -2.0),
    }
    # [[1, 2, 3], [4, 5, 6]] stored column by column still travels row by row
    fortran = np.asfortranarray(np.array([[1, 2, 3], [4, 5, 6]], dtype=np.float32))
    assert array_to_wire(fortran) == {
        "dtype": "<f4",
        "shape": [2, 3],
        "data": struct.pack("<6f", 1, 2, 3, 4, 5, 6),
    }


@pytest.mark.parametrize(
    ("kind", "dtype", "shape", "data", "expected"),
    [
        (RANGES, "<f4", [3], struct.pack("<3f", 0.5, 1.0, 10.0), [0.5, 1.0, 10.0]),
        (RANGES, "<f4", [0], b"", []),  # an empty scan is a valid shape
        (COV, "<f8", [3, 3], struct.pack("<9d", *range(9)), [[0, 1, 2], [3, 4, 5], [6, 7, 8]]),
        # C order: the data is row by row, each row a point (x, y)
        (POINTS, "<f8", [3, 2], struct.pack("<6d", 1, 2, 3, 4, 5, 6), [[1, 2], [3, 4], [5, 6]]),
        (OCCUPANCY, "|u1", [2, 3], bytes([0, 100, 255, 37, 1, 2]), [[0, 100, 255], [37, 1, 2]]),
    ],
)
def test_hand_built_wire_arrays_decode_to_their_values(kind, dtype, shape, data, expected):
    value = decode(wire(dtype, shape, data), holder(*kind)).value
    assert value.dtype == np.dtype(kind[0]) and value.shape == tuple(shape)
    np.testing.assert_array_equal(value, np.array(expected).reshape(shape))


def nan_f4(n=1):
    return struct.pack("<f", math.nan) * n


@pytest.mark.parametrize(
    ("kind", "value", "message"),
    [
        (RANGES, [1.0, 2.0], "an array must be a {dtype, shape, data} map"),
        (RANGES, {"dtype": "<f4", "shape": [0]}, "an array must be a map with exactly "
                                                 "dtype, shape and data"),
        (RANGES, {"dtype": "<f4", "shape": [0], "data": b"", "order": "C"},
         "an array must be a map with exactly dtype, shape and data"),
        (RANGES, {"dtype": "<f8", "shape": [1], "data": bytes(8)},
         "dtype must be '<f4', got '<f8'"),
        (RANGES, {"dtype": ">f4", "shape": [1], "data": bytes(4)},
         "dtype must be '<f4', got '>f4'"),  # big-endian is not the contract's
        (OCCUPANCY, {"dtype": "<u1", "shape": [1, 1], "data": b"\x00"},
         "dtype must be '|u1', got '<u1'"),
        (RANGES, {"dtype": "<f4", "shape": 2, "data": bytes(8)},
         "shape must be a list of non-negative integers"),
        (RANGES, {"dtype": "<f4", "shape": [-1], "data": b""},
         "shape must be a list of non-negative integers"),
        (RANGES, {"dtype": "<f4", "shape": [True], "data": bytes(4)},
         "shape must be a list of non-negative integers"),
        (RANGES, {"dtype": "<f4", "shape": [1.0], "data": bytes(4)},
         "shape must be a list of non-negative integers"),
        # 2^24 elements are allowed (and need 4 * 2^24 bytes), one more is not
        (RANGES, {"dtype": "<f4", "shape": [1 << 24], "data": b""},
         "data must be 67108864 bytes for shape [16777216]"),
        (RANGES, {"dtype": "<f4", "shape": [(1 << 24) + 1], "data": b""},
         "array of 16777217 elements is larger than allowed"),
        # 4096 x 4097 = 16781312 > 2^24
        (POINTS, {"dtype": "<f8", "shape": [4096, 4097], "data": b""},
         "array of 16781312 elements is larger than allowed"),
        (RANGES, {"dtype": "<f4", "shape": [3], "data": bytes(8)},
         "data must be 12 bytes for shape [3]"),
        (RANGES, {"dtype": "<f4", "shape": [3], "data": "twelve chars"},
         "data must be 12 bytes for shape [3]"),  # a msgpack str is not bin data
        # a shape of [] is one element (4 bytes), not a list of ranges
        (RANGES, {"dtype": "<f4", "shape": [], "data": bytes(4)}, "shape must be N, got []"),
        (RANGES, {"dtype": "<f4", "shape": [2, 1], "data": bytes(8)},
         "shape must be N, got [2, 1]"),
        (COV, {"dtype": "<f8", "shape": [9], "data": bytes(72)}, "shape must be 3x3, got [9]"),
        (COV, {"dtype": "<f8", "shape": [3, 2], "data": bytes(48)},
         "shape must be 3x3, got [3, 2]"),
        (COV, {"dtype": "<f8", "shape": [3, 3, 1], "data": bytes(72)},
         "shape must be 3x3, got [3, 3, 1]"),
        (POINTS, {"dtype": "<f8", "shape": [2, 3], "data": bytes(48)},
         "shape must be Nx2, got [2, 3]"),
        (OCCUPANCY, {"dtype": "|u1", "shape": [6], "data": bytes(6)},
         "shape must be NxN, got [6]"),
        (RANGES, {"dtype": "<f4", "shape": [2], "data": bytes(4) + nan_f4()},
         "array values must be finite"),
        (COV, {"dtype": "<f8", "shape": [3, 3], "data": struct.pack("<9d", *[0] * 8, math.inf)},
         "array values must be finite"),
        (POINTS, {"dtype": "<f8", "shape": [1, 2], "data": struct.pack("<2d", -math.inf, 0)},
         "array values must be finite"),
    ],
)  # fmt: skip
def test_bad_wire_arrays_are_refused_with_the_whole_reason(kind, value, message):
    with pytest.raises(MessageError) as err:
        decode(msgpack.packb({"value": value}), holder(*kind))
    assert str(err.value) == f"Holder: value: {message}"


def test_arrays_given_as_numpy_take_the_fields_dtype_and_are_checked_the_same():
    # float64 ranges become float32, big-endian points little-endian (values kept)
    ranges = holder(*RANGES)(value=np.array([1.5, 2.5])).value
    assert ranges.dtype.str == "<f4" and ranges.tolist() == [1.5, 2.5]
    points = holder(*POINTS)(value=np.array([[1.0, 2.0]], dtype=">f8")).value
    assert points.dtype.str == "<f8" and points.tolist() == [[1.0, 2.0]]
    for kind, array, message in (
        (RANGES, np.zeros((2, 2)), "shape must be N, got [2, 2]"),
        (COV, np.eye(2), "shape must be 3x3, got [2, 2]"),
        (RANGES, np.array([0.0, math.nan]), "array values must be finite"),
    ):
        with pytest.raises(MessageError) as err:
            validated({"value": array}, holder(*kind))
        assert str(err.value) == f"Holder: value: {message}"
    # occupancy is not float: 255 (unknown) is a value, not a non-finite one
    grid = holder(*OCCUPANCY)(value=np.full((2, 2), 255, np.uint8)).value
    assert grid.tolist() == [[255, 255], [255, 255]]


def test_refusals_name_the_model_and_what_was_wrong_in_one_line():
    with pytest.raises(MessageError) as err:
        decode(msgpack.packb([1.0]), Pose)
    assert str(err.value) == "Pose: payload must be a map, got list"
    # keys must be strings (contract section 3): an integer key is refused as not msgpack
    with pytest.raises(MessageError) as err:
        decode(msgpack.packb({1: 2.0}), Pose)
    assert re.fullmatch(r"Pose: payload is not msgpack \(.+\)", str(err.value))
    # a check of the whole message (the grid's values), not of one field, is "message"
    bad = unchecked_grid(1, 1, np.full((1, 1), 101, np.uint8))
    with pytest.raises(MessageError) as err:
        decode(encode(bad), Grid)
    assert str(err.value) == "Grid: message: occupancy values must be 0..100 or 255 (unknown)"
    # 2^70 does not fit msgpack's 64-bit integers
    with pytest.raises(MessageError) as err:
        encode(Event(stamp=0.0, kind="x", text="", data={"n": 2**70}))
    assert re.fullmatch(r"Event: cannot encode \(.+\)", str(err.value))


def test_free_form_maps_pack_bytes_as_bin_and_unpack_only_maps():
    # {"b": bin 1 [0x01], "n": 1}: fixmap 2, fixstr keys, bin 8 (0xc4) for the bytes
    packed = pack({"b": b"\x01", "n": 1})
    assert packed == b"\x82\xa1b\xc4\x01\x01\xa1n\x01"
    assert unpack_map(packed) == {"b": b"\x01", "n": 1}
    assert unpack_map(b"\x80") == {}
    with pytest.raises(MessageError) as err:
        unpack_map(b"\x93\x01\x02\x03")  # the array [1, 2, 3]
    assert str(err.value) == "payload must be a map, got list"
    for not_msgpack in (b"\xc1", b"\x82\xa1b", msgpack.packb({1: 2})):  # reserved, short, int key
        with pytest.raises(MessageError) as err:
            unpack_map(not_msgpack)
        assert re.fullmatch(r"payload is not msgpack \(.*\)", str(err.value))  # msgpack's text
