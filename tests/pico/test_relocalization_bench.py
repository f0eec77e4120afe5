import math

import numpy as np
import pytest

from common.geometry import point_segment_distance, polygon_segments
from pico.relocalization_bench import Episode, HospitalRun, robust_world, summary


def test_the_summary_counts_what_was_found_in_time_and_the_wrong_confident_tracks():
    runs = [
        HospitalRun(
            "a",
            [0],
            False,
            [Episode("start", 0.0, 2.0, 0.0), Episode("kidnap", 15.0, None, 3.0)],
            errors_m=[0.01, 0.02],
        ),
        HospitalRun(
            "b", [1], True, [Episode("start", 0.0, 0.0), Episode("kidnap", 15.0, 12.0, 1.5)]
        ),
    ]
    s = summary(runs)
    assert (s["starts_found"], s["starts"]) == (2, 2)
    assert (s["kidnaps_found"], s["kidnaps"]) == (0, 2)  # one never, one after 12 s > 10 s
    assert s["wrong_confident"] == 1 and s["wrong_s_max"] == 3.0  # 1.5 s is under the 2 s limit
    assert s["recovery_s_median"] == 12.0
    assert s["rms_cm"] == pytest.approx(math.sqrt((0.01**2 + 0.02**2) / 2) * 100)


def test_a_bench_hospital_closes_the_door_nearest_the_start_and_parks_a_trolley_beside_it():
    world, closed, trolley = robust_world(0)
    area = world.start_area
    assert area is not None
    centre = area.mean(axis=0)
    nearest = min(
        range(len(world.doors)),
        key=lambda i: float(point_segment_distance(centre[None], world.doors[i]).min()),
    )
    assert nearest in closed and world.sim.doors_closed == closed
    assert trolley
    box = np.asarray(world.sim.objects[-1].polygon)
    gap = float(point_segment_distance(box, polygon_segments(area)).min())
    assert gap == pytest.approx(0.1, abs=1e-3)
    walker = world.sim.movers[-1]
    assert walker.repeat and math.dist(walker.init_pose[:2], walker.final_pose[:2]) == (
        pytest.approx(3.0)
    )
    assert robust_world(1)[2] is False  # a trolley in every third hospital only
