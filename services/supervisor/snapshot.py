"""A snapshot at a cabinet (pure): the raw scan around the robot and its pose, as an image."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from common.geometry import FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH

SIZE_PX, PX_PER_M = 480, 60


def render_scan(points: NDArray[np.float64], title: str) -> NDArray[np.uint8]:
    """Robot-frame scan points ``(N, 2)`` drawn around the robot (x up), with ``title``."""
    image = np.full((SIZE_PX, SIZE_PX, 3), 255, dtype=np.uint8)
    centre = np.array([SIZE_PX / 2, SIZE_PX * 0.7])

    def px(xy: NDArray[np.float64]) -> NDArray[np.int32]:
        # robot x (forward) is up the image, robot y (left) is left
        return np.rint(centre + np.column_stack([-xy[:, 1], -xy[:, 0]]) * PX_PER_M).astype(np.int32)

    for x, y in px(points):
        if 0 <= x < SIZE_PX and 0 <= y < SIZE_PX:
            image[y, x] = (200, 60, 0)
    hl, hw = FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH
    box = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    cv2.polylines(image, [px(box)], True, (0, 0, 220), 2)
    cv2.putText(image, title, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.line(image, (10, SIZE_PX - 15), (10 + PX_PER_M, SIZE_PX - 15), (0, 0, 0), 2)
    cv2.putText(image, "1 m", (14, SIZE_PX - 22), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    return image
