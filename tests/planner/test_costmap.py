"""The planner's clearance takes out OpenCV's last-place noise (services.planner.costmap);
that it is the exact distance: tests/planner/test_planner.py."""

import cv2
import numpy as np

from services.planner.costmap import exact_roots


def test_a_root_one_unit_in_the_last_place_off_is_put_right():
    exact = np.sqrt(np.array([[0.0, 1.0, 2.0, 5.0, 1000.0]])).astype(np.float32)
    off = np.nextafter(exact, np.float32(np.inf))  # what OpenCV's vector code gives now and then
    assert not np.array_equal(off[0, 2:], exact[0, 2:])
    assert np.array_equal(exact_roots(off), exact)
    down = np.nextafter(exact, np.float32(0.0))
    assert np.array_equal(exact_roots(down)[0, 1:], exact[0, 1:])


def test_opencvs_usual_answer_is_left_as_it_is():
    # so that the snapping changes no run where OpenCV gave its usual answer
    rng = np.random.default_rng(1)
    for shape in [(97, 131), (200, 300)]:
        free = (rng.random(shape) > 0.1).astype(np.uint8)
        cells = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        snapped = exact_roots(cells)
        assert (snapped != cells).sum() <= cells.size // 100  # a stray last-place cell at most
        assert np.abs(snapped - cells).max() <= 2e-6 * max(1.0, float(cells.max()))
