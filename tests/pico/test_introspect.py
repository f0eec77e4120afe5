"""The pure parts of ``pico list``, ``pico hz`` and ``pico echo --field``."""

from __future__ import annotations

import math

import pytest

from pico.introspect import FieldError, field, periods, state_row, table, type_of


def test_periods_by_hand():
    stats = periods([0.0, 0.1, 0.3, 0.6])  # gaps 0.1, 0.2, 0.3
    assert stats is not None and stats.count == 3
    assert stats.mean == pytest.approx(0.2) and stats.rate_hz == pytest.approx(5.0)
    assert (stats.min, stats.max) == pytest.approx((0.1, 0.3))
    assert stats.std == pytest.approx(math.sqrt((0.01 + 0.0 + 0.01) / 3))
    assert periods([1.0]) is None


def test_the_type_comes_from_the_encoding():
    assert type_of("application/msgpack;pico.Scan") == "pico.Scan"
    assert type_of("application/msgpack") == "msgpack"
    assert type_of("zenoh/bytes") == "zenoh/bytes"


def test_a_field_path_reaches_into_maps_and_lists():
    message = {"clock": {"tocks": {"mapper": {"seq": 7}}}, "points": [[1, 2], [3, 4]]}
    assert field(message, "clock.tocks.mapper.seq") == 7
    assert field(message, "points.1.0") == 3 and field(message, "points.-1") == [3, 4]


@pytest.mark.parametrize(
    ("path", "said"),
    [
        ("clock.tick", "no field 'tick' in clock (it has: tocks)"),
        ("points.2", "points has 2 items, no item 2"),
        ("points.0.0.x", "points.0.0 is a int, it has no field 'x'"),
    ],
)
def test_a_missing_field_is_named_with_what_is_there(path, said):
    message = {"clock": {"tocks": {}}, "points": [[1, 2], [3, 4]]}
    with pytest.raises(FieldError) as caught:
        field(message, path)
    assert str(caught.value) == said


def test_a_state_row_has_the_common_columns_then_the_rest():
    data = {
        "service": "localizer", "status": "tracking", "rejected": {}, "rejected_total": 2,
        "errors": 0, "lockstep": {"tick": 41, "waiting_for": ["mapper"]}, "handled": 40,
        "handle_ms": {"p50": 1.234, "p99": 3.0}, "published": 40, "landmarks": {"lines": 9},
    }  # fmt: skip
    row = state_row("localizer", True, data)
    assert row[:8] == ["localizer", "yes", "tracking", "41", "40", "1.23", "2", "0"]
    assert row[8] == "waiting_for=mapper published=40"  # maps are left to `pico state NAME`
    assert state_row("sim", False, {"paused": True})[1:3] == ["no", "paused"]


def test_a_table_lines_up_its_columns():
    lines = table(["a", "bb", "rest"], [["long", "1", "x y"], ["s", "22222", ""]])
    assert lines == ["a     bb     rest", "long  1      x y", "s     22222"]
