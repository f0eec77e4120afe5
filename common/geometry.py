"""Plane geometry on numpy arrays, shared by the world loader, the simulator and the stack.

Segments are rows ``[x1, y1, x2, y2]`` in metres; poses are ``(x, y, a)`` with ``a`` in radians.
The robot footprint is an axis-aligned box in the robot frame: ``|x| <= half_length`` (forward),
``|y| <= half_width``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

# the shared type aliases: every module takes them from here
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
# a pose as plain numbers (x, y, a); not ``common.messages.Pose``, the message with a stamp
XYA = tuple[float, float, float]

FOOTPRINT_HALF_LENGTH = 0.10
FOOTPRINT_HALF_WIDTH = 0.20
# m: from the centre to a corner, how far a turn on the spot swings the footprint
FOOTPRINT_HALF_DIAGONAL = math.hypot(FOOTPRINT_HALF_LENGTH, FOOTPRINT_HALF_WIDTH)
MAX_VX, MAX_VY, MAX_VA = 0.5, 0.5, 1.2  # the contract's speed caps, m/s and rad/s


def footprint_extent(
    tilt: float, across: float = FOOTPRINT_HALF_WIDTH, along: float = FOOTPRINT_HALF_LENGTH
) -> float:
    """The footprint's half extent (m) across a line it travels along (the half width of the
    strip it sweeps; across a mouth it passes), turned ``tilt`` rad off that line, where its
    half extent is ``across`` across it and ``along`` along it at tilt 0: 0.2 and 0.1 m facing
    the travel (0.21 m on the diagonal), the other way round sideways."""
    return across * abs(math.cos(tilt)) + along * abs(math.sin(tilt))


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def wrap_angles(angles: ArrayLike) -> FloatArray:
    """Vectorised ``wrap_angle``."""
    arr = np.asarray(angles, dtype=float)
    wrapped = np.remainder(arr + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def compose(
    base: tuple[float, float, float], delta: tuple[float, float, float]
) -> tuple[float, float, float]:
    """``base (+) delta``: apply ``delta``, expressed in the frame of ``base``."""
    bx, by, ba = base
    dx, dy, da = delta
    c, s = math.cos(ba), math.sin(ba)
    return (bx + c * dx - s * dy, by + s * dx + c * dy, wrap_angle(ba + da))


def relative(
    base: tuple[float, float, float], pose: tuple[float, float, float]
) -> tuple[float, float, float]:
    """``pose`` expressed in the frame of ``base`` (the inverse of ``compose``)."""
    bx, by, ba = base
    c, s = math.cos(ba), math.sin(ba)
    dx, dy = pose[0] - bx, pose[1] - by
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose[2] - ba))


def polygon_segments(polygon: ArrayLike) -> FloatArray:
    """The closed outline of a polygon ``(N, 2)`` as ``(N, 4)`` segments."""
    pts = np.asarray(polygon, dtype=float).reshape(-1, 2)
    return np.hstack([pts, np.roll(pts, -1, axis=0)])


def box_polygon(x: float, y: float, a: float, length: float, width: float) -> FloatArray:
    """Corners ``(4, 2)`` of a ``length`` (along a) by ``width`` box centred at ``(x, y)``."""
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    c, s = math.cos(a), math.sin(a)
    corners: FloatArray = local @ np.array([[c, s], [-s, c]]) + np.array([x, y])
    return corners


def to_frame(segments: FloatArray, pose: tuple[float, float, float]) -> FloatArray:
    """Segments (or points) expressed in the frame of ``pose``."""
    x, y, a = pose
    c, s = math.cos(a), math.sin(a)
    px = segments[:, 0::2] - x
    py = segments[:, 1::2] - y
    out = np.empty_like(segments)
    out[:, 0::2] = c * px + s * py
    out[:, 1::2] = -s * px + c * py
    return out


def from_frame(segments: FloatArray, pose: tuple[float, float, float]) -> FloatArray:
    """Segments (or points) of the frame of ``pose`` in the frame ``pose`` is given in: the
    inverse of ``to_frame``."""
    x, y, a = pose
    c, s = math.cos(a), math.sin(a)
    out = np.empty_like(segments)
    out[:, 0::2] = c * segments[:, 0::2] - s * segments[:, 1::2] + x
    out[:, 1::2] = s * segments[:, 0::2] + c * segments[:, 1::2] + y
    return out


def closest_on_segments(points: FloatArray, segments: FloatArray) -> FloatArray:
    """The point of every segment ``(S, 4)`` closest to every point ``(P, 2)``: ``(P, S, 2)``."""
    p = np.asarray(points, dtype=float).reshape(-1, 1, 2)
    a = segments[None, :, 0:2]
    d = segments[None, :, 2:4] - a
    length2 = np.einsum("psk,psk->ps", d, d)
    t = np.einsum("psk,psk->ps", p - a, d) / np.where(length2 > 0, length2, 1.0)
    return np.asarray(a + np.clip(t, 0.0, 1.0)[..., None] * d)


def point_segment_distance(points: FloatArray, segments: FloatArray) -> FloatArray:
    """Distance from every point ``(P, 2)`` to every segment ``(S, 4)``: shape ``(P, S)``."""
    p = np.asarray(points, dtype=float).reshape(-1, 1, 2)
    return np.asarray(np.linalg.norm(p - closest_on_segments(points, segments), axis=-1))


def box_hits(local: FloatArray, half_length: float, half_width: float) -> NDArray[np.bool_]:
    """Which segments (in the box frame) touch or cross the box ``|x|<=hl, |y|<=hw``.

    Separating-axis test: a segment and a box overlap unless the x axis, the y axis or the
    segment's normal separates them.
    """
    x1, y1, x2, y2 = local[:, 0], local[:, 1], local[:, 2], local[:, 3]
    on_x = (np.minimum(x1, x2) <= half_length) & (np.maximum(x1, x2) >= -half_length)
    on_y = (np.minimum(y1, y2) <= half_width) & (np.maximum(y1, y2) >= -half_width)
    nx, ny = y1 - y2, x2 - x1
    reach = half_length * np.abs(nx) + half_width * np.abs(ny)
    # touching counts: allow for rounding when a segment ends exactly on the box's corner
    on_normal = np.abs(nx * x1 + ny * y1) <= reach * (1 + 1e-12) + 1e-15
    return np.asarray(on_x & on_y & on_normal)


def footprint_clearance(
    pose: tuple[float, float, float],
    segments: FloatArray,
    half_length: float = FOOTPRINT_HALF_LENGTH,
    half_width: float = FOOTPRINT_HALF_WIDTH,
) -> float:
    """Smallest distance (m) from the footprint at ``pose`` to any segment; 0.0 if they touch."""
    if len(segments) == 0:
        return math.inf
    local = to_frame(segments, pose)
    if box_hits(local, half_length, half_width).any():
        return 0.0
    ends = local.reshape(-1, 2)
    outside = np.maximum(np.abs(ends) - (half_length, half_width), 0.0)
    from_ends = float(np.min(np.hypot(outside[:, 0], outside[:, 1])))
    corners = np.array(
        [
            [half_length, half_width],
            [-half_length, half_width],
            [-half_length, -half_width],
            [half_length, -half_width],
        ]
    )
    from_corners = float(np.min(point_segment_distance(corners, local)))
    return min(from_ends, from_corners)


def segments_cross(first: FloatArray, second: FloatArray) -> bool:
    """True when two segments cross at a point interior to both (shared endpoints do not count)."""
    p, r = first[0:2], first[2:4] - first[0:2]
    q, s = second[0:2], second[2:4] - second[0:2]
    denom = r[0] * s[1] - r[1] * s[0]
    if abs(denom) < 1e-12:
        return False
    qp = q - p
    t = (qp[0] * s[1] - qp[1] * s[0]) / denom
    u = (qp[0] * r[1] - qp[1] * r[0]) / denom
    eps = 1e-9
    return bool(eps < t < 1.0 - eps and eps < u < 1.0 - eps)


def point_in_polygon(point: tuple[float, float], polygon: FloatArray) -> bool:
    """Even-odd rule test of a point against a polygon ``(N, 2)``."""
    x, y = point
    inside = False
    n = len(polygon)
    for i in range(n):
        x1, y1 = polygon[i]
        x2, y2 = polygon[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def segments_touch(first: FloatArray, second: FloatArray) -> NDArray[np.bool_]:
    """Whether every segment of ``first`` ``(A, 4)`` crosses or touches every segment of
    ``second`` ``(B, 4)``: ``(A, B)`` (parallel segments never count)."""
    p, r = first[:, None, 0:2], first[:, None, 2:4] - first[:, None, 0:2]
    q, s = second[None, :, 0:2], second[None, :, 2:4] - second[None, :, 0:2]
    qp = q - p
    denom = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / denom
        u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / denom
    return np.asarray((denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1))


def segment_distances(first: FloatArray, second: FloatArray) -> FloatArray:
    """Distance between every segment of ``first`` ``(A, 4)`` and of ``second`` ``(B, 4)``:
    ``(A, B)``, zero where they cross or touch."""
    crossing = segments_touch(first, second)
    ends = np.minimum(
        np.minimum(
            point_segment_distance(first[:, 0:2], second),
            point_segment_distance(first[:, 2:4], second),
        ),
        np.minimum(
            point_segment_distance(second[:, 0:2], first),
            point_segment_distance(second[:, 2:4], first),
        ).T,
    )
    return np.asarray(np.where(crossing, 0.0, ends))
