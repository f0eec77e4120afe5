"""World files (contract section 5): the course map, the shipped worlds and every refusal."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import worlds
from common.world import Cabinet, WorldError, world_from_dict
from worlds import load_world

# a byte-for-byte copy of ../shared/maps/hospital-2019-course.json, so that a clone tests alone
COURSE_MAP = Path(__file__).resolve().parents[1] / "data/hospital-2019-course.json"
SHARED_COURSE_MAP = Path(__file__).resolve().parents[3] / "shared/maps/hospital-2019-course.json"


@pytest.mark.skipif(not SHARED_COURSE_MAP.exists(), reason="no ../shared next to this checkout")
def test_course_map_copy_is_identical_to_the_shared_one():
    assert COURSE_MAP.read_bytes() == SHARED_COURSE_MAP.read_bytes()


# ---------------------------------------------------------------------------------------------
# the course's own map loads as it is


def test_course_map_loads_as_is():
    world = load_world(COURSE_MAP)
    assert world.points.shape == (56, 2)
    assert world.walls.shape == (40, 4)
    assert len(world.cabinets) == 4
    extent = world.points.max(axis=0) - world.points.min(axis=0)
    assert extent.tolist() == pytest.approx([6.7, 6.4])
    assert world.doors == []
    assert world.start_area is None
    assert world.name == "hospital-2019-course"
    # wall 0 is points 0 -> 1: (0, 0) -> (0, 2)
    assert world.walls[0].tolist() == [0.0, 0.0, 0.0, 2.0]


# Worked by hand from the point list: the square of each cabinet, its front (first segment) and
# the target = the centre of the square of side 0.4 on the outer side of the front, facing it.
COURSE_TARGETS = [
    # cabinet 0: square 0.2..0.6 x 3.4..3.8, front 40->41 along y = 3.4: target below, facing +y
    (0.4, 3.2, math.pi / 2),
    # cabinet 1: square 0.2..0.6 x 0.2..0.6, front 46->47 along y = 0.6: target above, facing -y
    (0.4, 0.8, -math.pi / 2),
    # cabinet 2: square 0.2..0.6 x 5.8..6.2, front 48->49 along y = 5.8: target below, facing +y
    (0.4, 5.6, math.pi / 2),
    # cabinet 3: square 6.1..6.5 x 2.6..3.0, front 54->55 along y = 3.0: target above, facing -y
    (6.3, 3.2, -math.pi / 2),
]


@pytest.mark.parametrize("index", range(4))
def test_course_cabinet_targets(index):
    cabinet = load_world(COURSE_MAP).cabinets[index]
    assert cabinet.id == index
    assert cabinet.front_length == pytest.approx(0.4)
    assert cabinet.target == pytest.approx(COURSE_TARGETS[index], abs=1e-9)
    assert cabinet.reached(COURSE_TARGETS[index])


def test_course_cabinet_front_and_normal():
    cabinet = load_world(COURSE_MAP).cabinets[0]
    assert cabinet.front.tolist() == pytest.approx([0.2, 3.4, 0.6, 3.4])
    assert cabinet.front_normal.tolist() == pytest.approx([0.0, -1.0])


def test_robot_map_has_no_sim():
    course = load_world(COURSE_MAP)
    assert "sim" not in course.robot_map()
    assert course.robot_map() == json.loads(COURSE_MAP.read_text())
    hospital = load_world("hospital")
    assert "sim" in hospital.raw
    robot = hospital.robot_map()
    assert "sim" not in robot
    assert {"points", "walls", "cabinets", "doors", "start_area"} <= set(robot)


# ---------------------------------------------------------------------------------------------
# shipped worlds


def test_shipped_worlds_are_listed():
    names = worlds.shipped()
    assert {"hospital", "escape_small_exit", "escape_block_walls"} <= set(names)
    assert names == sorted(names)


@pytest.mark.parametrize("name", worlds.shipped())
def test_every_shipped_world_loads(name):
    world = load_world(name)
    assert world.name == name
    assert len(world.walls) > 0
    assert world.sim.start is not None


def _shoelace(polygon):
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_hospital_world():
    world = load_world("hospital")
    assert len(world.cabinets) == 6
    assert len(world.doors) == 10
    assert len(world.sim.doors_closed) == 1
    assert len(world.sim.movers) == 2
    assert len(world.sim.objects) == 3
    area = world.start_area
    assert area is not None
    size = area.max(axis=0) - area.min(axis=0)
    assert size.tolist() == pytest.approx([1.0, 1.0])
    assert abs(_shoelace(area)) == pytest.approx(1.0)  # an axis-aligned 1 x 1 m square
    start = world.sim.start
    assert area[:, 0].min() < start.x < area[:, 0].max()
    assert area[:, 1].min() < start.y < area[:, 1].max()


# ---------------------------------------------------------------------------------------------
# Cabinet.reached (course cabinet 0: target (0.4, 3.2) facing +pi/2, square 0.2..0.6 x 3.0..3.4)

CAB0 = Cabinet(
    0, np.array([[0.2, 3.4], [0.6, 3.4], [0.6, 3.8], [0.2, 3.8]], dtype=float)
)  # same as the course map's cabinet 0, built by hand
UP = math.pi / 2


@pytest.mark.parametrize(
    ("pose", "reached"),
    [
        ((0.4, 3.2, UP), True),
        ((0.25, 3.05, UP + 0.15), True),  # near a corner of the square, yaw within 0.2
        ((0.55, 3.35, UP - 0.19), True),
        ((0.4, 3.2, UP + 0.19 - 2 * math.pi), True),  # same heading, other branch
        ((0.4, 2.95, UP), False),  # below the square
        ((0.65, 3.2, UP), False),  # right of the square
        ((0.15, 3.2, UP), False),  # left of the square
        ((0.4, 3.6, UP), False),  # inside the cabinet
        ((0.4, 3.2, UP + 0.25), False),  # yaw off by 0.25 rad
        ((0.4, 3.2, UP - 0.21), False),  # yaw off by 0.21 rad
        ((0.4, 3.2, -UP), False),  # facing away
    ],
)
def test_cabinet_reached(pose, reached):
    assert CAB0.reached(pose) is reached  # a plain bool: it goes into JSON run reports
    assert json.dumps(CAB0.reached(pose)) == json.dumps(reached)


def test_cabinet_reached_across_the_pi_seam():
    # a cabinet whose front faces +x: the robot in front of it must face -x (yaw = pi)
    cabinet = Cabinet(1, np.array([[1.4, 0.4], [1.4, 0.0], [1.0, 0.0], [1.0, 0.4]], dtype=float))
    tx, ty, ta = cabinet.target
    assert (tx, ty) == pytest.approx((1.6, 0.2))
    assert abs(abs(ta) - math.pi) < 1e-9
    assert cabinet.reached((1.6, 0.2, -math.pi + 0.1))
    assert cabinet.reached((1.6, 0.2, math.pi - 0.1))
    assert not cabinet.reached((1.6, 0.2, -math.pi + 0.3))
    assert not cabinet.reached((1.6, 0.2, 0.0))


# ---------------------------------------------------------------------------------------------
# refusals: one line naming the file, the field and the entry

SQUARE_POINTS = [
    {"x": -2.0, "y": -2.0},
    {"x": 2.0, "y": -2.0},
    {"x": 2.0, "y": 2.0},
    {"x": -2.0, "y": 2.0},
]
SQUARE_WALLS = [[0, 1], [1, 2], [2, 3], [3, 0]]


def room(**extra):
    """A closed 4 x 4 m room centred on the origin; ``extra`` adds or replaces keys."""
    data = {"points": [dict(p) for p in SQUARE_POINTS], "walls": [list(w) for w in SQUARE_WALLS]}
    data.update(extra)
    return data


def write(tmp_path, content, name="world.json"):
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def refused(path, *fragments):
    """Load ``path``, expect a WorldError, check it is one line starting with the path."""
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


def test_valid_room_loads(tmp_path):
    world = load_world(write(tmp_path, room()))
    assert world.walls.shape == (4, 4)
    assert world.source == str(tmp_path / "world.json")


def test_missing_file(tmp_path):
    refused(tmp_path / "nowhere.json", "cannot read")


def test_invalid_json_names_line_and_column(tmp_path):
    # line 2 is `"points": [,]`: the comma is the 12th character
    path = write(tmp_path, '{\n"points": [,]\n}')
    refused(path, "not valid JSON", "line 2 column 12")


def test_top_level_not_an_object(tmp_path):
    refused(write(tmp_path, "[1, 2]"), "JSON object")


def test_wall_index_out_of_range(tmp_path):
    path = write(tmp_path, room(walls=[[0, 1], [1, 7]]))
    refused(path, "walls[1][1]", "out of range", "7")


def test_negative_wall_index(tmp_path):
    refused(write(tmp_path, room(walls=[[0, 1], [-1, 2]])), "walls[1][0]")


def test_nan_coordinate(tmp_path):
    text = json.dumps(room()).replace('{"x": 2.0, "y": 2.0}', '{"x": NaN, "y": 2.0}')
    assert "NaN" in text
    refused(write(tmp_path, text), "points[2].x", "finite")


def test_infinite_coordinate(tmp_path):
    text = json.dumps(room()).replace('{"x": 2.0, "y": 2.0}', '{"x": 2.0, "y": Infinity}')
    refused(write(tmp_path, text), "points[2].y")


def test_string_instead_of_number(tmp_path):
    data = room()
    data["points"][1]["y"] = "-2.0"
    refused(write(tmp_path, data), "points[1].y", "number")


def test_string_instead_of_index(tmp_path):
    refused(write(tmp_path, room(walls=[[0, 1], [1, "2"]])), "walls[1][1]")


def test_missing_points(tmp_path):
    refused(write(tmp_path, {"walls": []}), "points")


GOOD_CABINET = [(-1.5, -1.5), (-1.1, -1.5), (-1.1, -1.1), (-1.5, -1.1)]


def cabinet_room(cabinet_points, chain):
    """The room with a good cabinet 0 and cabinet 1 = ``chain`` over ``cabinet_points``."""
    data = room()
    data["points"] += [{"x": x, "y": y} for x, y in GOOD_CABINET]
    data["cabinets"] = [[[4 + i, 4 + (i + 1) % 4] for i in range(4)]]
    data["points"] += [{"x": x, "y": y} for x, y in cabinet_points]
    data["cabinets"].append([[8 + a, 8 + b] for a, b in chain])
    return data


def test_self_crossing_cabinet(tmp_path):
    # a bow-tie: (0, 0) -> (1, 1) -> (1, 0) -> (0, 1) -> back; its 1st and 3rd segments cross
    bow_tie = [(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]
    path = write(tmp_path, cabinet_room(bow_tie, [(0, 1), (1, 2), (2, 3), (3, 0)]))
    refused(path, "cabinets[1]", "self-crossing")


def test_unclosed_cabinet_chain(tmp_path):
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    path = write(tmp_path, cabinet_room(square, [(0, 1), (1, 2), (2, 3)]))
    refused(path, "cabinets[1]", "closed chain")


def test_cabinet_with_a_gap_in_the_chain(tmp_path):
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    path = write(tmp_path, cabinet_room(square, [(0, 1), (1, 2), (3, 0), (2, 3)]))
    refused(path, "cabinets[1][2]", "closed chain")


def test_cabinet_with_two_segments(tmp_path):
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    path = write(tmp_path, cabinet_room(square, [(0, 1), (1, 0)]))
    refused(path, "cabinets[1]", "3 segments")


def test_zero_length_wall(tmp_path):
    data = room()
    data["points"].append({"x": 2.0, "y": 2.0})  # point 4 is point 2 again
    data["walls"].append([2, 4])
    refused(write(tmp_path, data), "walls[4]", "zero length")


def test_empty_door(tmp_path):
    refused(write(tmp_path, room(doors=[[[0, 1]], []])), "doors[1]")


def test_two_start_areas(tmp_path):
    square = [[0, 1], [1, 2], [2, 3], [3, 0]]
    refused(write(tmp_path, room(start_area=[square, square])), "start_area", "one polygon")


# One wall inside the room (walls[4]): at x = 1 from y = -1 to 1, or at y = 1 from x = -1 to 1.
# The footprint is 0.2 m along the robot's x and 0.4 m along its y.
INNER = {
    "vertical": ((1.0, -1.0), (1.0, 1.0)),
    "horizontal": ((-1.0, 1.0), (1.0, 1.0)),
}


def inner_wall_room(which, start):
    data = room()
    (x1, y1), (x2, y2) = INNER[which]
    data["points"] += [{"x": x1, "y": y1}, {"x": x2, "y": y2}]
    data["walls"].append([4, 5])
    x, y, a = start
    data["sim"] = {"start": {"x": x, "y": y, "a": a}}
    return data


@pytest.mark.parametrize(
    ("which", "start"),
    [
        ("vertical", (1.0, 0.0, 0.0)),  # centre on the wall
        ("vertical", (0.95, 0.0, 0.0)),  # front edge at x = 1.05
        ("vertical", (1.08, 0.0, 0.0)),  # rear edge at x = 0.98
        ("vertical", (0.85, 0.0, math.pi / 2)),  # turned: the 0.4 m side reaches x = 1.05
        ("vertical", (0.92, 1.15, 0.0)),  # corner region: box 0.82..1.02 x 0.95..1.35
        ("horizontal", (0.0, 0.85, 0.0)),  # box y 0.65..1.05
        ("horizontal", (0.0, 0.95, math.pi / 2)),  # turned: box y 0.85..1.05
        ("horizontal", (0.0, 1.9, 0.0)),  # box reaches y = 2.1 through the outer wall
    ],
)
def test_start_overlapping_a_wall(tmp_path, which, start):
    path = write(tmp_path, inner_wall_room(which, start))
    message = refused(path, "sim.start", "walls[")
    if start[1] < 1.5:
        assert "walls[4]" in message


@pytest.mark.parametrize(
    ("which", "start"),
    [
        ("vertical", (0.85, 0.0, 0.0)),  # front edge at x = 0.95
        ("vertical", (0.75, 0.0, math.pi / 2)),  # turned: side reaches x = 0.95
        ("vertical", (1.15, 0.0, math.pi)),  # beyond the wall, facing it
        ("horizontal", (0.0, 0.75, 0.0)),  # box y 0.55..0.95
        ("horizontal", (0.0, 0.85, math.pi / 2)),  # turned: box y 0.75..0.95
    ],
)
def test_start_clear_of_a_wall(tmp_path, which, start):
    world = load_world(write(tmp_path, inner_wall_room(which, start)))
    assert (world.sim.start.x, world.sim.start.y) == start[:2]


def test_start_inside_a_cabinet(tmp_path):
    # a 1 x 1 m cabinet; the footprint at its centre touches none of its edges
    big = [(0.5, 0.5), (1.5, 0.5), (1.5, 1.5), (0.5, 1.5)]
    data = cabinet_room(big, [(0, 1), (1, 2), (2, 3), (3, 0)])
    data["sim"] = {"start": {"x": 1.0, "y": 1.0, "a": 0.3}}
    refused(write(tmp_path, data), "sim.start", "cabinets[1]")


def test_start_inside_an_object_or_mover(tmp_path):
    data = room(
        sim={
            "start": {"x": 0.0, "y": 0.0},
            "objects": [{"polygon": [[-1, -1], [1, -1], [1, 1], [-1, 1]]}],
        }
    )
    refused(write(tmp_path, data, "object.json"), "sim.start", "sim.objects[0]")
    mover = {
        "length": 1.0,
        "width": 1.0,
        "velocity": 0.3,
        "trigger_radius": 1.0,
        "init_pose": [0.3, 0.0, 0.0],
        "final_pose": [1.5, 0.0, 0.0],
    }
    data = room(sim={"start": {"x": 0.0, "y": 0.0}, "movers": [mover]})
    refused(write(tmp_path, data, "mover.json"), "sim.start", "sim.movers[0]")


def door_room(closed):
    # walls[4] from (1, -2) to (1, -0.5) and a door from (1, -0.5) to (1, 0.5) in front of the robot
    data = room()
    data["points"] += [{"x": 1.0, "y": -0.5}, {"x": 1.0, "y": 0.5}, {"x": 1.0, "y": -2.0}]
    data["walls"].append([6, 4])
    data["doors"] = [[[4, 5]]]
    data["sim"] = {"start": {"x": 0.95, "y": 0.0, "a": 0.0}, "doors_closed": closed}
    return data


def test_start_in_an_open_or_closed_door(tmp_path):
    assert load_world(write(tmp_path, door_room([]), "open.json")).sim.doors_closed == []
    refused(write(tmp_path, door_room([0]), "closed.json"), "sim.start", "doors[0]")


def test_doors_closed_index_out_of_range(tmp_path):
    data = door_room([0, 3])
    data["sim"]["start"] = {"x": -1.0, "y": 0.0}
    refused(write(tmp_path, data), "sim.doors_closed[1]", "out of range")


def test_unknown_top_level_key(tmp_path):
    data = room()
    data["wals"] = data.pop("walls")
    refused(write(tmp_path, data), "unknown key 'wals'", "did you mean 'walls'")


def test_unknown_key_in_sim(tmp_path):
    path = write(tmp_path, room(sim={"strat": {"x": 0.0, "y": 0.0}}))
    refused(path, "sim", "unknown key 'strat'", "did you mean 'start'")


def test_unknown_key_in_sim_noise(tmp_path):
    path = write(tmp_path, room(sim={"noise": {"lazer": 0.01}}))
    refused(path, "sim.noise", "unknown key 'lazer'", "did you mean 'laser'")


def mover(init, final):
    return {
        "length": 0.4,
        "width": 0.4,
        "velocity": 0.3,
        "trigger_radius": 1.0,
        "init_pose": init,
        "final_pose": final,
    }


def test_mover_that_goes_nowhere(tmp_path):
    movers = [mover([1.0, 1.0, 0.0], [1.0, -1.0, 0.0]), mover([-1.0, 1.0, 0.5], [-1.0, 1.0, 0.5])]
    path = write(tmp_path, room(sim={"start": {"x": 0.0, "y": 0.0}, "movers": movers}))
    refused(path, "sim.movers[1]", "same place")


def test_mover_with_negative_velocity(tmp_path):
    bad = mover([1.0, 1.0, 0.0], [1.0, -1.0, 0.0])
    bad["velocity"] = -0.1
    refused(write(tmp_path, room(sim={"movers": [bad]})), "sim.movers[0].velocity")


def test_zero_length_finish(tmp_path):
    refused(write(tmp_path, room(sim={"finish": [[1.0, 1.0], [1.0, 1.0]]})), "sim.finish")


def test_underscore_keys_are_ignored(tmp_path):
    data = room(_comment="top level note")
    data["points"][0]["_comment"] = 0
    data["sim"] = {
        "_note": "sim note",
        "start": {"x": 0.0, "y": 0.0, "a": 0.0, "_why": "centre"},
        "movers": [{**mover([1.0, 1.0, 0.0], [1.0, -1.0, 0.0]), "_c": 1}],
        "noise": {"laser": 0.02, "_unit": "m"},
    }
    world = load_world(write(tmp_path, data))
    assert world.sim.noise.laser == 0.02
    assert len(world.sim.movers) == 1
    assert world.raw["_comment"] == "top level note"


def test_world_from_dict_names_its_source():
    assert world_from_dict(room()).walls.shape == (4, 4)
    with pytest.raises(WorldError) as info:
        world_from_dict(room(walls=[[0, 9]]), "generated")
    message = str(info.value)
    assert message.startswith("generated: walls[0][1]: ")
    assert "\n" not in message
    with pytest.raises(WorldError) as info:
        world_from_dict(room(walls=[[0, 9]]))
    assert str(info.value).startswith("<world>: ")


def test_cabinets_are_checked_against_the_map_naming_the_first_unknown():
    from worlds import load_world

    world = load_world("hospital")
    known = [c.id for c in world.cabinets]
    assert world.check_cabinets([known[-1], known[0]]) == [known[-1], known[0]]
    with pytest.raises(ValueError, match=re.escape(f"has no cabinet 99 (it has {known})")):
        world.check_cabinets([known[0], 99, 98])


# ---------------------------------------------------------------------------------------------
# Cabinet.reached off the axes, and on the square's edges

# A cabinet turned by atan2(0.6, 0.8): front (0, 0) -> (0.32, 0.24), 0.4 m long along
# d = (0.8, 0.6); the body on the left of d, corners (0.08, 0.56) and (-0.24, 0.32) =
# front + 0.4 * (-0.6, 0.8). Outward normal n = (0.6, -0.8) (away from the centre (0.04, 0.28));
# target = front middle (0.16, 0.12) + 0.2 * n = (0.28, -0.04), facing -n = (-0.6, 0.8), that is
# yaw = pi - atan(4 / 3) rad; the square's side directions are n and d.
SLANTED = Cabinet(5, np.array([[0.0, 0.0], [0.32, 0.24], [0.08, 0.56], [-0.24, 0.32]]))
SLANTED_YAW = math.pi - math.atan(4.0 / 3.0)


def slanted_pose(along, out, yaw=SLANTED_YAW):
    """The pose ``along`` m along the front (d) and ``out`` m along n from the target."""
    return (0.28 + 0.8 * along + 0.6 * out, -0.04 + 0.6 * along - 0.8 * out, yaw)


def test_slanted_cabinet_target_faces_its_front():
    assert SLANTED.front_normal.tolist() == pytest.approx([0.6, -0.8], abs=1e-12)
    assert SLANTED.target == pytest.approx((0.28, -0.04, SLANTED_YAW), abs=1e-12)


@pytest.mark.parametrize(
    ("along", "out", "reached"),
    [
        (0.0, 0.0, True),
        (0.18, 0.0, True),  # 0.02 m inside the square's side edge
        (-0.18, 0.18, True),  # near the corner away from the front
        (0.18, -0.18, True),  # near the corner at the front's end
        # 0.25 m along d is outside; a square turned by 90 degrees the wrong way (sides along
        # (-0.8, 0.6) or (0.8, -0.8)) would put it 0.07 or 0.04 m from the centre, inside
        (0.25, 0.0, False),
        (-0.25, 0.0, False),
        (0.0, 0.25, False),  # 0.25 m out from the front, beyond the square
        (0.0, -0.25, False),  # 0.05 m behind the front edge: inside the cabinet
    ],
)
def test_slanted_cabinet_square_follows_the_front(along, out, reached):
    assert SLANTED.reached(slanted_pose(along, out)) is reached


def test_slanted_cabinet_yaw_tolerance():
    assert SLANTED.reached(slanted_pose(0.0, 0.0, SLANTED_YAW + 0.19))
    assert not SLANTED.reached(slanted_pose(0.0, 0.0, SLANTED_YAW - 0.21))


# A cabinet x 1.0..1.5, y 0.0..0.5 with its front on x = 1.0: target (0.75, 0.25) facing +x
# (yaw 0), square x 0.5..1.0, y 0.0..0.5. Every number here is exact in binary (0.25, 0.5, 0.2
# and their sums), so the edges are hit to the last bit.
EXACT = Cabinet(2, np.array([[1.0, 0.5], [1.0, 0.0], [1.5, 0.0], [1.5, 0.5]]))


@pytest.mark.parametrize(
    "pose",
    [
        (0.5, 0.25, 0.0),  # on the far edge, 0.25 m out from the target
        (0.75, 0.5, 0.0),  # on a side edge, 0.25 m along the front
        (0.75, 0.0, 0.0),  # on the other side edge
        (0.5, 0.5, 0.2),  # a corner, the yaw exactly 0.2 rad off
        (0.75, 0.25, -0.2),
    ],
)
def test_cabinet_square_and_yaw_limit_are_closed(pose):
    assert EXACT.target == (0.75, 0.25, 0.0)
    assert EXACT.reached(pose) is True


# ---------------------------------------------------------------------------------------------
# the geometry a world hands out


def test_world_without_walls_has_an_empty_4_column_array(tmp_path):
    # a map of cabinets only: no walls, 0 segments of [x1, y1, x2, y2]
    data = {"points": [{"x": x, "y": y} for x, y in GOOD_CABINET], "cabinets": [SQUARE_WALLS]}
    world = load_world(write(tmp_path, data))
    assert world.walls.shape == (0, 4)
    # the cabinet's 4 edges, in chain order: (-1.5, -1.5) -> (-1.1, -1.5) -> ...
    expected = [
        [-1.5, -1.5, -1.1, -1.5],
        [-1.1, -1.5, -1.1, -1.1],
        [-1.1, -1.1, -1.5, -1.1],
        [-1.5, -1.1, -1.5, -1.5],
    ]
    assert world.static_segments().tolist() == expected


def test_object_segments_are_the_closed_outlines():
    # a triangle and a 1 x 1 m square, each outline closed back to its first corner
    objects = [
        {"polygon": [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]},
        {"polygon": [[-1.5, 0.5], [-0.5, 0.5], [-0.5, 1.5], [-1.5, 1.5]]},
    ]
    world = world_from_dict(room(sim={"objects": objects}))
    assert world.object_segments().tolist() == [
        [0.0, 0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0, 0.0],
        [-1.5, 0.5, -0.5, 0.5],
        [-0.5, 0.5, -0.5, 1.5],
        [-0.5, 1.5, -1.5, 1.5],
        [-1.5, 1.5, -1.5, 0.5],
    ]
    assert world_from_dict(room()).object_segments().shape == (0, 4)


def test_static_segments_are_walls_then_cabinets_then_objects():
    data = cabinet_room([(0.5, 0.5), (1.0, 0.5), (1.0, 1.0)], [(0, 1), (1, 2), (2, 0)])
    data["sim"] = {"objects": [{"polygon": [[-1.0, 1.0], [-0.5, 1.0], [-0.5, 1.5]]}]}
    world = world_from_dict(data)
    rows = world.static_segments().tolist()
    # 4 walls, cabinet 0's 4 edges, cabinet 1's 3, the object's 3
    assert len(rows) == 4 + 4 + 3 + 3
    assert rows[:4] == [
        [-2.0, -2.0, 2.0, -2.0],
        [2.0, -2.0, 2.0, 2.0],
        [2.0, 2.0, -2.0, 2.0],
        [-2.0, 2.0, -2.0, -2.0],
    ]
    assert rows[4] == [-1.5, -1.5, -1.1, -1.5]
    assert rows[8:11] == [[0.5, 0.5, 1.0, 0.5], [1.0, 0.5, 1.0, 1.0], [1.0, 1.0, 0.5, 0.5]]
    assert rows[11:] == [[-1.0, 1.0, -0.5, 1.0], [-0.5, 1.0, -0.5, 1.5], [-0.5, 1.5, -1.0, 1.0]]


# ---------------------------------------------------------------------------------------------
# refusals, the whole message: "<file>: <field and entry>: <problem>"


def refused_exactly(path, where, problem):
    with pytest.raises(WorldError) as info:
        load_world(path)
    assert str(info.value) == f"{path}: {where}: {problem}"


def test_missing_file_message(tmp_path):
    path = tmp_path / "nowhere.json"
    refused_exactly(path, "cannot read world file", "No such file or directory")


def test_top_level_array_message(tmp_path):
    path = write(tmp_path, "[1, 2]")
    with pytest.raises(WorldError) as info:
        load_world(path)
    assert str(info.value) == f"{path}: a world must be a JSON object"


def test_unknown_top_level_key_names_the_world(tmp_path):
    data = room()
    data["wals"] = data.pop("walls")
    refused_exactly(write(tmp_path, data), "world", "unknown key 'wals' (did you mean 'walls'?)")


def test_wall_index_one_past_the_last_point(tmp_path):
    # 4 points: index 4 is the first one out of range
    path = write(tmp_path, room(walls=[[0, 1], [4, 2]]))
    refused_exactly(path, "walls[1][0]", "point index 4 out of range (4 points)")


def test_cabinet_index_out_of_range_names_the_cabinet_segment(tmp_path):
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    # cabinet 1's points are 8..11; its segment 2 ends at point 8 + 9 = 17 of 12
    path = write(tmp_path, cabinet_room(square, [(0, 1), (1, 2), (2, 9), (3, 0)]))
    refused_exactly(path, "cabinets[1][2][1]", "point index 17 out of range (12 points)")


def test_door_index_out_of_range_names_the_door_segment(tmp_path):
    path = write(tmp_path, room(doors=[[[0, 1]], [[2, 3], [3, 6]]]))
    refused_exactly(path, "doors[1][1][1]", "point index 6 out of range (4 points)")


def test_empty_door_message(tmp_path):
    path = write(tmp_path, room(doors=[[[0, 1]], []]))
    refused_exactly(path, "doors[1]", "a door needs at least one segment")


def test_two_start_areas_message(tmp_path):
    square = [[0, 1], [1, 2], [2, 3], [3, 0]]
    path = write(tmp_path, room(start_area=[square, square, square]))
    refused_exactly(path, "start_area", "one polygon expected, got 3")


def test_start_area_errors_name_start_area_0(tmp_path):
    path = write(tmp_path, room(start_area=[[[0, 1], [1, 2], [2, 5], [3, 0]]]))
    refused_exactly(path, "start_area[0][2][1]", "point index 5 out of range (4 points)")
    path = write(tmp_path, room(start_area=[[[0, 1], [1, 2]]]), "short.json")
    refused_exactly(path, "start_area[0]", "a polygon needs at least 3 segments, got 2")


def test_bow_tie_names_the_two_crossing_segments(tmp_path):
    # (0, 0) -> (1, 1) -> (1, 0) -> (0, 1): segment 0 (the rising diagonal) crosses segment 2
    # (the falling one) at (0.5, 0.5)
    bow_tie = [(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]
    path = write(tmp_path, cabinet_room(bow_tie, [(0, 1), (1, 2), (2, 3), (3, 0)]))
    refused_exactly(path, "cabinets[1]", "self-crossing polygon (segments 0 and 2 cross)")


def test_bow_tie_crossing_the_last_segment(tmp_path):
    # (0, 0) -> (1, 0) -> (0, 1) -> (1, 1): segment 1 (1, 0)-(0, 1) crosses the closing
    # segment 3 (1, 1)-(0, 0) at (0.5, 0.5); only the pair (0, 3) is skipped as neighbours
    bow_tie = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
    path = write(tmp_path, cabinet_room(bow_tie, [(0, 1), (1, 2), (2, 3), (3, 0)]))
    refused_exactly(path, "cabinets[1]", "self-crossing polygon (segments 1 and 3 cross)")


def test_self_crossing_object_names_its_polygon(tmp_path):
    bow_tie = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]
    objects = [{"polygon": [[-1.0, -1.0], [-0.5, -1.0], [-0.5, -0.5]]}, {"polygon": bow_tie}]
    path = write(tmp_path, room(sim={"objects": objects}))
    refused_exactly(
        path, "sim.objects[1].polygon", "self-crossing polygon (segments 0 and 2 cross)"
    )


def test_doors_closed_index_one_past_the_last_door(tmp_path):
    data = door_room([0, 1])
    data["sim"]["start"] = {"x": -1.0, "y": 0.0}
    refused_exactly(
        write(tmp_path, data), "sim.doors_closed[1]", "door index 1 out of range (1 doors)"
    )


def test_mover_that_goes_nowhere_message(tmp_path):
    movers = [mover([1.0, 1.0, 0.0], [1.0, -1.0, 0.0]), mover([-1.0, 1.0, 0.5], [-1.0, 1.0, 0.5])]
    path = write(tmp_path, room(sim={"movers": movers}))
    refused_exactly(path, "sim.movers[1]", "init_pose and final_pose are the same place")


def test_zero_length_finish_message(tmp_path):
    path = write(tmp_path, room(sim={"finish": [[1.0, 1.0], [1.0, 1.0]]}))
    refused_exactly(path, "sim.finish", "the finish line has zero length")


def test_start_on_a_wall_message_gives_the_position(tmp_path):
    # the inner wall x = 1, |y| <= 1 (walls[4]) through the footprint at (0.95, 0.5)
    path = write(tmp_path, inner_wall_room("vertical", (0.95, 0.5, 0.0)))
    refused_exactly(path, "sim.start", "the robot's footprint at (0.95, 0.5) overlaps walls[4]")


def test_start_inside_an_object_away_from_the_diagonal(tmp_path):
    # the object is x 0.5..1.5, y -1.5..-0.5 and the footprint at its centre (1, -1) touches
    # none of its edges; the point (-1, -1) or (1, 1) is outside it
    square = [[0.5, -1.5], [1.5, -1.5], [1.5, -0.5], [0.5, -0.5]]
    data = room(sim={"start": {"x": 1.0, "y": -1.0}, "objects": [{"polygon": square}]})
    refused_exactly(
        write(tmp_path, data),
        "sim.start",
        "the robot's footprint at (1.0, -1.0) overlaps sim.objects[0]",
    )


def test_teleport_targets_are_checked_like_the_start(tmp_path):
    # jump 0 lands in the open; jump 1 at (1.0, 0.25) puts the footprint across walls[4] (x = 1)
    data = inner_wall_room("vertical", (-1.0, 0.0, 0.0))
    data["sim"]["teleports"] = [
        {"at_s": 5.0, "x": 0.0, "y": -1.5, "a": 1.0},
        {"at_s": 9.0, "x": 1.0, "y": 0.25, "a": 0.0},
    ]
    path = write(tmp_path, data)
    refused_exactly(
        path, "sim.teleports[1]", "the robot's footprint at (1.0, 0.25) overlaps walls[4]"
    )
    data["sim"]["teleports"].pop()
    world = load_world(write(tmp_path, data, "ok.json"))
    assert [(j.x, j.y, j.a) for j in world.sim.teleports] == [(0.0, -1.5, 1.0)]


def test_neighbouring_segments_may_overlap_by_the_closing_tolerance(tmp_path):
    # cabinet 1 is the square 0.5..1.5 m with two corners given twice, 1e-6 m apart (the chain
    # check accepts ends within about 1e-5 x 0.5 m): segment 1 starts at (1.5 - 1e-6,
    # 0.5 - 1e-6), just below segment 0, and segment 3 ends at (0.5 + 1e-6, 0.5 - 1e-6), so
    # each neighbour of segment 0 crosses it 1e-6 m from the shared corner. Neighbours share a
    # corner and are never compared; only the pairs (0, 2) and (1, 3) are, and they are apart.
    eps = 1e-6
    corners = [
        (0.5, 0.5),
        (1.5, 0.5),
        (1.5 - eps, 0.5 - eps),
        (1.5, 1.5),
        (0.5, 1.5),
        (0.5 + eps, 0.5 - eps),
    ]
    world = load_world(write(tmp_path, cabinet_room(corners, [(0, 1), (2, 3), (3, 4), (4, 5)])))
    polygon = world.cabinets[1].polygon.tolist()
    assert polygon == [[0.5, 0.5], [1.5 - eps, 0.5 - eps], [1.5, 1.5], [0.5, 1.5]]
