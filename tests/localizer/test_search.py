"""Initialization: the pose from one scan and the map, on simulated scans."""

import math

import numpy as np
import pytest

from common.features import scan_points
from common.geometry import wrap_angle
from pico.localizer_bench import initialize, random_starts, with_start
from services.localizer.landmarks import map_landmarks
from services.localizer.search import (
    LaserScan,
    LikelihoodField,
    SearchParams,
    beam_agreement,
    beam_evidence,
    grid_positions,
    refine,
    search,
)
from services.sim.core import ANGLE_INCREMENT, ANGLE_MIN, RANGE_MAX, RANGE_MIN, SimCore
from tests.conftest import door_room, square_room
from worlds import load_world

HOSPITAL = load_world("hospital")


def laser(tick):
    return LaserScan(tick.ranges.astype(float), ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)


def points_of(tick):
    return scan_points(tick.ranges, ANGLE_MIN, ANGLE_INCREMENT, RANGE_MIN, RANGE_MAX)[0]


def test_the_likelihood_field_is_the_distance_to_the_nearest_wall():
    field = LikelihoodField(np.array([[0.0, 0.0, 4.0, 0.0]]), resolution=0.02, margin=2.0)
    d = field.lookup(np.array([[2.0, 1.0], [5.0, 0.0], [-1.0, -1.0]]))
    np.testing.assert_allclose(d, [1.0, 1.0, math.sqrt(2)], atol=0.03)


@pytest.mark.parametrize("start", random_starts(HOSPITAL, 20, seed=2026))
def test_initialization_finds_any_start_pose_in_the_start_area_within_3_s(start):
    took, pose = initialize(HOSPITAL, start, seed=int(1000 * start[0]))
    assert took <= 3.0
    assert math.hypot(pose[0] - start[0], pose[1] - start[1]) < 0.03
    assert abs(wrap_angle(pose[2] - start[2])) < math.radians(1.0)


def test_refine_pulls_a_nearby_guess_onto_the_true_pose():
    start = (1.1, 4.6, 2.0)
    tick = SimCore(with_start(HOSPITAL, start), seed=3).observe()
    segments = map_landmarks(HOSPITAL).segments
    pose = refine(points_of(tick)[::4], segments, (1.2, 4.5, 2.05), iterations=15)
    assert math.hypot(pose[0] - start[0], pose[1] - start[1]) < 0.01
    assert abs(wrap_angle(pose[2] - start[2])) < 0.005


def test_beam_agreement_is_high_at_the_truth_and_punishes_seeing_through_walls():
    start = (6.0, 2.0, 0.5)  # room 1
    tick = SimCore(with_start(HOSPITAL, start), seed=1).observe()
    segments = map_landmarks(HOSPITAL).segments
    at_truth = beam_agreement(laser(tick), segments, start, 0.05)
    assert at_truth > 0.85
    # half a metre to the left, some beams now end beyond the map's walls
    assert beam_agreement(laser(tick), segments, (6.0, 2.5, 0.5), 0.05) < 0.3


@pytest.mark.parametrize("closed", [True, False])
def test_a_door_in_either_state_agrees_with_the_map_and_only_a_closed_one_cuts_beams(closed):
    # facing a door 2 m ahead, 1 m wide: the beams within atan(0.5 / 2) of ahead meet it
    world = door_room(1.0, 0.5, -1.0, doors_closed=[0] if closed else [])
    tick = SimCore(world, seed=4).observe()
    pose = (-1.0, 0.0, 0.0)
    segments, doors = world.walls, np.vstack(world.doors)
    angles = ANGLE_MIN + ANGLE_INCREMENT * np.arange(len(tick.ranges))
    on_door = float((np.abs(angles) <= math.atan2(0.5, 2.0)).mean())
    agree, beyond = beam_evidence(laser(tick), segments, pose, 0.05, doors)
    assert agree == pytest.approx(1.0, abs=0.005) and beyond == 0.0
    # a map that takes the door for an opening: a closed door's beams agree with nothing
    agree_open, beyond_open = beam_evidence(laser(tick), segments, pose, 0.05)
    assert agree_open == pytest.approx(1.0 - on_door if closed else 1.0, abs=0.005)
    assert beyond_open == 0.0
    # every 4th beam gives the same shares
    assert beam_evidence(laser(tick), segments, pose, 0.05, doors, stride=4)[0] == pytest.approx(
        1.0, abs=0.01
    )


def test_a_featureless_square_room_is_not_a_confident_fit():
    # four identical corners: four poses fit equally well, and the search must say so
    world = square_room(4.0, start={"x": 0.7, "y": -0.4, "a": 0.3})
    tick = SimCore(world, seed=0).observe()
    segments = world.walls
    params = SearchParams()
    field = LikelihoodField(segments, params.resolution)
    positions = grid_positions(field, np.array([-1.8, -1.8]), np.array([1.8, 1.8]), 0.1, 0.12)
    yaws = np.arange(-math.pi, math.pi, params.yaw_step)
    result = search(field, segments, laser(tick), points_of(tick), positions, yaws, params)
    assert result is not None and not result.confident
    assert result.fit > 0.9 and result.runner_up > 0.9
