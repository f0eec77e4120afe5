import math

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
    MessageError,
    Odometry,
    OpenDoor,
    Path,
    Pose,
    PoseEstimate,
    Scan,
    Speak,
    Twist,
    decode,
    encode,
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


def test_grid_shape_and_values_are_checked():
    bad = Grid.model_construct(
        stamp=0.0,
        resolution=0.1,
        origin_x=0.0,
        origin_y=0.0,
        width=3,
        height=2,
        occupancy=np.full((2, 3), 101, np.uint8),
    )
    with pytest.raises(MessageError, match=r"0\.\.100 or 255"):
        decode(encode(bad), Grid)
    wrong = Grid.model_construct(
        stamp=0.0,
        resolution=0.1,
        origin_x=0.0,
        origin_y=0.0,
        width=2,
        height=2,
        occupancy=np.zeros((2, 3), np.uint8),
    )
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
