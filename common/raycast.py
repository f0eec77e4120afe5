"""Laser ray casting against line segments (pure numpy, no I/O).

``cast`` visits only the beams each segment can be hit by: it computes the segment's angular
interval seen from the laser, turns it into a range of beam indices, and evaluates the beam-line
intersection for those (beam, segment) pairs alone, keeping the nearest per beam. For a room seen
from inside, each beam meets a handful of segments instead of all of them. ``cast_all_pairs`` is
the straightforward every-beam-against-every-segment cast, kept as the reference for tests and
the benchmark.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from common.geometry import FloatArray, to_frame


def cast(
    pose: tuple[float, float, float],
    segments: FloatArray,
    angle_min: float,
    angle_increment: float,
    beams: int,
) -> FloatArray:
    """Range (m) along each beam to the nearest segment; ``inf`` where no segment is hit.

    Beam ``i`` points at ``angle_min + i * angle_increment`` in the robot frame of ``pose``.
    """
    out = np.full(beams, np.inf)
    if len(segments) == 0:
        return out
    local = to_frame(segments, pose)
    x1, y1, x2, y2 = local[:, 0], local[:, 1], local[:, 2], local[:, 3]
    ex, ey = x2 - x1, y2 - y1
    numerator = x1 * ey - y1 * ex  # cross(P1, E): zero when the laser is on the segment's line
    th1 = np.arctan2(y1, x1)
    sweep = np.arctan2(y2, x2) - th1
    sweep = np.where(
        sweep > math.pi, sweep - 2 * math.pi, np.where(sweep < -math.pi, sweep + 2 * math.pi, sweep)
    )
    low = np.where(sweep >= 0, th1, th1 + sweep)
    low = np.where(low <= -math.pi, low + 2 * math.pi, low)
    high = low + np.abs(sweep)
    usable = np.abs(numerator) > 1e-12
    # An interval that runs past +pi continues from -pi: cast that part again, shifted.
    wraps = usable & (high > math.pi)
    owner = np.flatnonzero(usable)
    if wraps.any():
        shifted = np.flatnonzero(wraps)
        low = np.concatenate([low[owner], low[shifted] - 2 * math.pi])
        high = np.concatenate([high[owner], high[shifted] - 2 * math.pi])
        owner = np.concatenate([owner, shifted])
    else:  # the common case: no interval runs past +pi
        low, high = low[owner], high[owner]
    first = np.maximum(np.ceil((low - angle_min) / angle_increment - 1e-9), 0).astype(np.int64)
    last = np.minimum(np.floor((high - angle_min) / angle_increment + 1e-9), beams - 1).astype(
        np.int64
    )
    counts = np.maximum(last - first + 1, 0)
    total = int(counts.sum())
    if total == 0:
        return out
    pair_owner = np.repeat(owner, counts)
    starts = np.cumsum(counts) - counts
    beam = np.arange(total) - np.repeat(starts - first, counts)
    cos, sin = _beam_directions(angle_min, angle_increment, beams)
    denominator = cos[beam] * ey[pair_owner] - sin[beam] * ex[pair_owner]
    with np.errstate(divide="ignore", invalid="ignore"):
        ranges = numerator[pair_owner] / denominator
    ranges = np.where(ranges > 0, ranges, np.inf)
    np.minimum.at(out, beam, ranges)
    return out


@functools.lru_cache(maxsize=8)
def _beam_directions(
    angle_min: float, angle_increment: float, beams: int
) -> tuple[FloatArray, FloatArray]:
    """Cosine and sine of every beam's angle in the robot frame (the same numbers for every
    scan of one laser, so computed once; read-only, as they are shared)."""
    angle = angle_min + np.arange(beams) * angle_increment
    cos, sin = np.cos(angle), np.sin(angle)
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin


def cast_all_pairs(
    pose: tuple[float, float, float],
    segments: FloatArray,
    angle_min: float,
    angle_increment: float,
    beams: int,
) -> FloatArray:
    """Reference cast: every beam against every segment in one ``(beams, segments)`` array."""
    x, y, a = pose
    angles = a + angle_min + np.arange(beams) * angle_increment
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    px, py = segments[None, :, 0] - x, segments[None, :, 1] - y
    ex, ey = (
        segments[None, :, 2] - segments[None, :, 0],
        segments[None, :, 3] - segments[None, :, 1],
    )
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (px * ey - py * ex) / denom
        u = (px * dy - py * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    return np.asarray(np.where(hit, t, np.inf).min(axis=1))
