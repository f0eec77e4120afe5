"""The views, checked at pixels where a wall, the path and the robot must be (no golden images)."""

import math

import numpy as np

from common.render import (
    CONCAVE,
    ESTIMATE,
    PATH,
    SCAN,
    MapFrame,
    Scene,
    render_map,
    render_pov,
)
from tests.conftest import square_room

WORLD = square_room(4.0)  # walls on x = +-2 and y = +-2
FRAME = MapFrame.around(WORLD, width_px=420)


# worked by hand, not with the renderer's transform: 420 px wide less two 20 px margins over the
# room's 4 m is 95 px/m; the image is 380 + 40 px high plus a 40 px caption strip below, so the
# room's bottom edge (y = -2) is at row 460 - 40 - 20 = 400 and y grows upwards
SCALE = (420 - 40) / 4.0


def pixel(image, xy):
    col, row = round(20 + (xy[0] + 2.0) * SCALE), round(400 - (xy[1] + 2.0) * SCALE)
    return tuple(int(v) for v in image[row, col])


def test_the_frame_is_95_px_per_metre_with_y_up():
    assert FRAME.size == (420, 460)
    assert FRAME.px(np.array([-2.0, -2.0])).tolist() == [20, 400]
    assert FRAME.px(np.array([2.0, 2.0])).tolist() == [400, 20]


def test_the_world_map_shows_walls_the_path_and_the_robot_where_they_are():
    path = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.0]])
    scene = Scene(world=WORLD, estimate=(0.5, 1.0, math.pi / 2), path=path, status="tracking")
    image = render_map(scene, FRAME)
    assert max(pixel(image, (2.0, 0.0))) < 80  # the east wall is dark
    assert pixel(image, (0.0, -1.5)) == PATH  # the middle of the path's first leg
    assert pixel(image, (1.5, 0.0)) == PATH  # and of its second
    assert pixel(image, (0.5, 1.0)) == ESTIMATE  # the robot's centre, filled
    assert pixel(image, (-1.0, 0.5)) == (255, 255, 255)  # empty floor stays white
    # the robot is drawn turned: at 90 degrees its 0.4 m width lies along x, its 0.2 m length
    # along y (behind it is floor; ahead of it the heading line)
    assert pixel(image, (0.5 + 0.17, 1.0)) == ESTIMATE
    assert pixel(image, (0.5, 1.0 - 0.15)) == (255, 255, 255)
    assert pixel(image, (0.5, 1.0 + 0.15)) == ESTIMATE


def test_the_grid_darkens_occupied_cells_only():
    occupancy = np.full((10, 10), 255, dtype=np.uint8)  # 1 m x 1 m of 10 cm cells from (-1, -1)
    occupancy[2, 3] = 100  # cell centre (-0.65, -0.75)
    occupancy[5, 5] = 0  # known free
    scene = Scene(world=WORLD, occupancy=occupancy, grid_origin=(-1.0, -1.0), grid_resolution=0.1)
    image = render_map(scene, FRAME)
    assert max(pixel(image, (-0.65, -0.75))) <= 60
    assert pixel(image, (-0.45, -0.45)) == (255, 255, 255)
    assert pixel(image, (-0.25, -0.75)) == (255, 255, 255)  # unknown is not drawn


def test_the_point_of_view_puts_the_scan_ahead_up_and_matched_corners_in_colour():
    points = np.array([[1.0, 0.0], [1.0, 0.5], [0.5, -1.0]])
    scene = Scene(scan_points=points, features={"corners": [[1.0, 0.5, "concave", 3]], "lines": []})
    image = render_pov(scene)
    centre = np.array([240, 336])  # POV_SIZE / 2, 0.7 * POV_SIZE
    ahead = centre + np.array([0, -60])  # 1 m forward is 60 px up
    assert tuple(int(v) for v in image[ahead[1], ahead[0]]) == SCAN
    right = centre + np.array([60, -30])  # 1 m to the right (-y), 0.5 m forward
    assert tuple(int(v) for v in image[right[1], right[0]]) == SCAN
    corner = centre + np.array([-30, -60])  # (1.0, 0.5): left is left
    assert tuple(int(v) for v in image[corner[1], corner[0]]) == CONCAVE
