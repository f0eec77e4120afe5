"""The localizer's logic, one scan at a time (pure: no Zenoh, no clock).

``Localizer.step`` takes a scan's points and the odometry reading of its tick and returns the
pose estimate with its status:

- ``initializing``: no pose yet. The scan is searched for in the start area (any heading),
  then, if that does not fit with confidence (a localizer restarted mid-mission), over the
  whole map. Searches that are not sure are retried every ``retry_s``.
- ``tracking``: the EKF. Odometry predicts every scan; lines are matched and fused first (they
  fix the heading and the distance to walls), then corners and wall ends, each matched to the
  most likely visible landmark of its signature inside the Mahalanobis gate. Like AMCL's
  ``update_min_d``/``update_min_a``, a scan is only used for a correction once the robot has
  moved ``correct_distance`` or turned ``correct_angle`` since the last one, or
  ``correct_interval`` has passed: scans a few millimetres apart add little but cost most of
  the localizer's time; in between, the estimate is the odometry prediction.
- ``lost``: the scan has stopped fitting the map at the estimate for ``lost_after_s`` (few
  points near a wall), or the covariance has outgrown its bound. The estimate then runs on
  odometry alone, marked lost, while a search around the last good pose, widening with the
  distance driven since, looks for the pose again.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from common.config import StrictModel
from common.features import FeatureParams, scan_points
from common.geometry import (
    XYA,
    FloatArray,
    compose,
    point_in_polygon,
    point_segment_distance,
    polygon_segments,
    relative,
    wrap_angle,
)
from common.world import World
from services.localizer import ekf
from services.localizer.landmarks import MapLandmarks, line_overlaps, map_landmarks, visible_corners
from services.localizer.observations import ObservationParams, Observations, observe
from services.localizer.search import (
    LaserScan,
    LikelihoodField,
    SearchParams,
    SearchResult,
    beam_evidence,
    distinct,
    grid_positions,
    inlier_fraction,
    positions_in_polygon,
    search,
    subsample,
    to_world,
)

Status = Literal["initializing", "tracking", "lost"]


class LocalizerParams(StrictModel):
    """Everything tunable in the localizer (metres, radians, seconds of simulated time)."""

    features: FeatureParams = FeatureParams()
    observations: ObservationParams = ObservationParams()
    motion: ekf.MotionNoise = ekf.MotionNoise()
    search: SearchParams = SearchParams()
    gate: float = Field(9.21, gt=0)  # chi-square, 2 degrees of freedom, 99 %
    range_max: float = Field(9.0, gt=0)  # landmarks farther away are not tried
    fov_half: float = Field(1.95, gt=0)
    initial_std: tuple[float, float, float] = (0.03, 0.03, 0.02)
    retry_s: float = Field(0.5, ge=0)
    start_area_slack: float = Field(0.3, ge=0)  # a start-area fit may end this far outside it
    check_points: int = Field(200, ge=10)  # scan points of the per-scan fit check
    lost_inliers: float = Field(0.3, ge=0, le=1)
    lost_beyond: float = Field(0.15, ge=0, le=1)  # more beams than this through walls: bad
    check_stride: int = Field(4, ge=1)  # every this-th beam is cast for the fit check
    recover_fit: float = Field(0.9, gt=0, le=1)  # a search around a lost pose must fit this
    lost_after_s: float = Field(1.0, ge=0)
    max_position_std: float = Field(0.25, gt=0)
    max_yaw_std: float = Field(0.15, gt=0)
    recover_radius: float = Field(1.0, gt=0)  # search box half-side around the last good pose
    recover_growth: float = Field(0.3, ge=0)  # ... plus this per metre driven since
    global_search: SearchParams = SearchParams(
        position_step=0.2, yaw_step=math.radians(4.0), kernel=0.24, score_points=80
    )
    global_retry_s: float = Field(1.0, ge=0)
    local_recover_s: float = Field(2.0, ge=0)  # lost this long: search the whole map
    weak_margin: float = Field(0.02, ge=0)  # a lead this small must hold for `confirm` searches
    confirm: int = Field(3, ge=1)
    confirm_turn: float = Field(0.3, ge=0)  # rad turned since a counted view: a new view
    confirm_move: float = Field(0.2, ge=0)  # ... or metres moved
    correct_distance: float = Field(0.1, ge=0)  # m driven since the last correction ...
    correct_angle: float = Field(0.1, ge=0)  # ... or rad turned ...
    correct_interval: float = Field(0.2, ge=0)  # ... or s passed: correct on this scan


@dataclass
class Estimate:
    stamp: float
    mu: FloatArray
    sigma: FloatArray
    status: Status
    matched_lines: int = 0
    matched_points: int = 0
    inliers: float = 0.0
    corrected: bool = False  # False: the odometry prediction alone (or a search that failed)
    debug: dict[str, Any] = field(default_factory=dict)


class Localizer:
    """EKF tracking with search-based initialization and recovery on one map."""

    def __init__(self, world: World, params: LocalizerParams | None = None) -> None:
        self.params = params if params is not None else LocalizerParams()
        self.world = world
        self.landmarks: MapLandmarks = map_landmarks(world)
        # a door may be open or closed: a point on it fits, and no beam must find it there
        self.doors: FloatArray = np.vstack([np.zeros((0, 4)), *world.doors])
        self.field = LikelihoodField(
            np.vstack([self.landmarks.segments, self.doors]), self.params.search.resolution
        )
        self.status: Status = "initializing"
        self.mu = np.zeros(3)
        self.sigma = np.diag([1e3, 1e3, math.pi**2])
        self.odom: XYA | None = None
        self.last_search_stamp = -math.inf
        self.last_good: XYA | None = None
        self.driven_since_good = 0.0
        self.bad_since: float | None = None
        self.lost_since = -math.inf
        self.beyond = 0.0  # share of checked beams through walls at the last correction
        self.searches = 0
        self.search_ms = 0.0
        self.times_lost = 0
        self.last_search: SearchResult | None = None
        self.start_area_failed = False
        self.pending: tuple[XYA, XYA, int] | None = None  # a weak winner, its odometry, count
        self.last_correction: tuple[float, XYA] | None = None  # stamp and odometry
        self.corrections = 0
        self.hint: tuple[XYA, XYA] | None = None  # a pose once tracked, and its odometry

    def resume(self, pose: XYA, odom: XYA) -> None:
        """Start from a pose tracked before (a restart mid-mission): ``pose`` when odometry
        read ``odom``. The first search covers a box around it, moved on by the odometry since;
        a confident pose there is taken unless the whole map is sure of another, else the
        search goes on as without."""
        self.hint = (pose, odom)

    # --- hand-over between search and EKF ---------------------------------------------
    def _start_tracking(self, pose: XYA) -> None:
        self.mu = np.array(pose)
        self.sigma = np.diag(np.square(self.params.initial_std))
        self.status = "tracking"
        self.bad_since = None
        self.last_good = pose
        self.driven_since_good = 0.0

    def _search(self, scan: LaserScan, points: FloatArray, stamp: float, odom: XYA) -> XYA | None:
        """Search for the pose as the status asks; the pose once it is sure of one.

        Initializing: the start area, then (not sure there) the whole map. Lost: the box
        around the estimate, grown by the distance driven since the last good pose, and after
        ``local_recover_s`` without success the whole map (the pose held before was wrong, or
        the robot was carried off)."""
        wide = self._wide(stamp)
        retry = self.params.global_retry_s if wide else self.params.retry_s
        if stamp - self.last_search_stamp < retry:
            return None
        self.last_search_stamp = stamp
        started = time.perf_counter()
        p = self.params.search
        if self.hint is not None:
            found = self._from_hint(scan, points, odom)
            self.search_ms = (time.perf_counter() - started) * 1000
            if found is not None:
                return found
            self.last_search_stamp = -math.inf  # search as without a hint at the next scan
            return None
        if wide:
            result = self._whole_map(scan, points)
        elif self.status == "lost":
            box = self._box(self.mu[:2], self.driven_since_good)
            result = self._verified(scan, points, self._run_search(scan, points, box, p))
        else:
            assert self.world.start_area is not None
            area = positions_in_polygon(
                self.field, self.world.start_area, p.position_step, p.clearance
            )
            result = self._run_search(scan, points, area, p)
            if result is not None and not self._near_start_area(result.pose):
                result = None  # refined out of the area: the scan fits somewhere else better
        self.searches += 1
        self.search_ms = (time.perf_counter() - started) * 1000
        self.last_search = result
        accepted = self._accept(result, odom)
        if self.status == "initializing" and not wide:
            # a weak lead in the start area is confirmed there; anything less: search the map
            self.start_area_failed = accepted is None and self.pending is None
            if self.start_area_failed:
                self.last_search_stamp = -math.inf  # search the whole map at the next scan
        return accepted

    def _from_hint(self, scan: LaserScan, points: FloatArray, odom: XYA) -> XYA | None:
        """The pose near the hint that the scan confidently fits, unless the whole map
        confidently puts the robot elsewhere (tried once)."""
        assert self.hint is not None
        (pose, then), self.hint = self.hint, None
        moved = compose(pose, relative(then, odom))
        box = self._box(np.array(moved[:2]), math.hypot(odom[0] - then[0], odom[1] - then[1]))
        result = self._run_search(scan, points, box, self.params.search)
        self.searches += 1
        self.last_search = result
        # confident there (clutter in view keeps a true pose under ``recover_fit``), and not
        # beaten elsewhere: the robot may have been carried off while the localizer was down
        if result is None or not result.confident:
            return None
        whole = self._whole_map(scan, points)
        if whole is not None and whole.confident and self._elsewhere(whole, result):
            return None
        return result.pose

    def _verified(
        self, scan: LaserScan, points: FloatArray, local: SearchResult | None
    ) -> SearchResult | None:
        """A pose found around a lost estimate, if the whole map agrees: the box may not
        hold the pose (a kidnapping), and a view that fits there may fit as well elsewhere."""
        if local is None or local.fit < self.params.recover_fit:
            return None
        whole = self._whole_map(scan, points)
        if whole is None or not whole.confident:
            return None
        return whole if self._elsewhere(whole, local) else local

    def _box(self, centre: FloatArray, driven: float) -> FloatArray:
        """Search positions around ``centre``: ``recover_radius`` plus ``recover_growth`` per
        metre ``driven`` since the pose was last known."""
        p, half = self.params.search, self.params.recover_radius
        half += self.params.recover_growth * driven
        return grid_positions(
            self.field, centre - half, centre + half, p.position_step, p.clearance
        )

    def _whole_map(self, scan: LaserScan, points: FloatArray) -> SearchResult | None:
        return self._run_search(scan, points, self._global_positions(), self.params.global_search)

    def _elsewhere(self, whole: SearchResult, local: SearchResult) -> bool:
        """Whether the whole map's best pose is another hypothesis than ``local``'s."""
        return distinct(whole.pose, [local.pose], self.params.global_search)

    def _wide(self, stamp: float) -> bool:
        """Whether the next search covers the whole map."""
        if self.status == "lost":
            return stamp - self.lost_since >= self.params.local_recover_s
        return self.start_area_failed or self.world.start_area is None

    def _run_search(
        self, scan: LaserScan, points: FloatArray, positions: FloatArray, params: SearchParams
    ) -> SearchResult | None:
        yaws = np.arange(-math.pi, math.pi, params.yaw_step)
        segments = self.landmarks.segments
        return search(self.field, segments, scan, points, positions, yaws, params, self.doors)

    def _accept(self, result: SearchResult | None, odom: XYA) -> XYA | None:
        """A confident search, or a weakly leading pose that ``confirm`` searches from as many
        views agreed on (moved by the odometry in between). A view counts once the robot has
        turned ``confirm_turn`` or moved ``confirm_move`` since the last one that counted:
        the same view searched again confirms nothing, whatever it leads to."""
        if result is None:
            return None
        if result.confident:
            self.pending = None
            return result.pose
        if (
            result.fit < self.params.search.min_fit
            or result.fit - result.runner_up < self.params.weak_margin
        ):
            self.pending = None
            return None
        count = 1
        if self.pending is not None:
            pose, then, seen = self.pending
            expected = compose(pose, relative(then, odom))
            same = (
                math.hypot(expected[0] - result.pose[0], expected[1] - result.pose[1]) < 0.2
                and abs(wrap_angle(expected[2] - result.pose[2])) < 0.2
            )
            if same and not self._new_view(then, odom):
                return None  # the lead holds, but from the view that counted already
            count = seen + 1 if same else 1
        self.pending = (result.pose, odom, count)
        if count >= self.params.confirm:
            self.pending = None
            return result.pose
        return None

    def _new_view(self, then: XYA, now: XYA) -> bool:
        p = self.params
        return (
            math.hypot(now[0] - then[0], now[1] - then[1]) >= p.confirm_move
            or abs(wrap_angle(now[2] - then[2])) >= p.confirm_turn
        )

    def _near_start_area(self, pose: XYA) -> bool:
        area = self.world.start_area
        if area is None:
            return False
        inside = point_in_polygon((pose[0], pose[1]), area)
        distance = float(point_segment_distance(np.array(pose[:2]), polygon_segments(area)).min())
        return inside or distance <= self.params.start_area_slack

    def _global_positions(self) -> FloatArray:
        segments = self.landmarks.segments.reshape(-1, 2)
        return grid_positions(
            self.field,
            segments.min(axis=0),
            segments.max(axis=0),
            self.params.global_search.position_step,
            self.params.global_search.clearance,
        )

    # --- EKF -------------------------------------------------------------------------------
    def _fuse_lines(self, obs: Observations) -> NDArray[np.int64]:
        """Fuse the measured lines; the map segment each one matched, or -1."""
        if len(obs.line_z) == 0:
            return np.zeros(0, dtype=np.int64)
        pose = (float(self.mu[0]), float(self.mu[1]), float(self.mu[2]))
        z_hat, h = ekf.expected_lines(self.mu, self.landmarks.lines)
        seen = to_world(obs.line_segments.reshape(-1, 2), pose).reshape(-1, 4)
        length = np.hypot(*(obs.line_segments[:, 2:4] - obs.line_segments[:, 0:2]).T)
        allowed = line_overlaps(self.landmarks, seen) >= np.minimum(0.2, 0.5 * length)[:, None]
        nu = ekf.innovations(obs.line_z[:, None, :], z_hat[None])
        s = ekf.innovation_covariance(h[None], self.sigma, obs.line_q[:, None])
        d2 = ekf.mahalanobis(nu, s)
        matched = ekf.associate(d2, allowed, self.params.gate, exclusive=False)
        self._update(obs.line_z, obs.line_q, matched, ekf.expected_lines, self.landmarks.lines)
        return matched

    def _fuse_points(self, obs: Observations) -> NDArray[np.int64]:
        """Fuse corners and wall ends; the landmark each observation matched, or -1."""
        none = np.full(len(obs.point_z), -1, dtype=np.int64)
        if len(obs.point_z) == 0 or self.landmarks.count == 0:
            return none
        visible = visible_corners(
            self.landmarks, self.mu, self.params.range_max, self.params.fov_half
        )
        if not visible.any():
            return none
        z_hat, h = ekf.expected_points(self.mu, self.landmarks.points)
        allowed = visible[None, :] & (self.landmarks.kinds[None, :] == obs.kinds[:, None])
        nu = ekf.innovations(obs.point_z[:, None, :], z_hat[None])
        s = ekf.innovation_covariance(h[None], self.sigma, obs.point_q[:, None])
        matched = ekf.associate(ekf.mahalanobis(nu, s), allowed, self.params.gate)
        self._update(obs.point_z, obs.point_q, matched, ekf.expected_points, self.landmarks.points)
        return matched

    def _update(
        self,
        z: FloatArray,
        q: FloatArray,
        matched: NDArray[np.int64],
        expected: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]],
        landmarks: FloatArray,
    ) -> None:
        """One batch update with the matched observations, linearised at the current mean."""
        rows = np.flatnonzero(matched >= 0)
        if len(rows) == 0:
            return
        z_hat, h = expected(self.mu, landmarks[matched[rows]])
        nu = ekf.innovations(z[rows], z_hat)
        self.mu, self.sigma = ekf.update(self.mu, self.sigma, nu, h, q[rows])

    def _check(self, scan: LaserScan, points: FloatArray, stamp: float) -> float:
        """Fit of the scan at the estimate; marks the localizer lost when it stays poor (few
        points near a wall, or beams that reach through walls: a wrong pose that happens to
        put points near walls) or the covariance is past its bounds."""
        pose = (float(self.mu[0]), float(self.mu[1]), float(self.mu[2]))
        inliers = inlier_fraction(
            self.field,
            subsample(points, self.params.check_points),
            pose,
            self.params.search.inlier_distance,
        )
        # only the beams through walls count here, and they are the same whatever the doors
        # (a beam is past a wall when it reaches beyond the map cast through every door)
        _, beyond = beam_evidence(
            scan,
            self.landmarks.segments,
            pose,
            self.params.search.beam_tolerance,
            None,
            self.params.check_stride,
        )
        self.beyond = beyond
        if inliers >= self.params.lost_inliers and beyond <= self.params.lost_beyond:
            self.bad_since = None
        elif self.bad_since is None:
            self.bad_since = stamp
        position_std = math.sqrt(max(self.sigma[0, 0], self.sigma[1, 1]))
        too_wide = (
            position_std > self.params.max_position_std
            or math.sqrt(self.sigma[2, 2]) > self.params.max_yaw_std
        )
        stale = self.bad_since is not None and stamp - self.bad_since >= self.params.lost_after_s
        if too_wide or stale:
            self.status = "lost"
            self.lost_since = stamp
            self.last_search_stamp = -math.inf  # search at once
            self.times_lost += 1
            self.bad_since = None
        elif self.bad_since is None:
            self.last_good = (float(self.mu[0]), float(self.mu[1]), float(self.mu[2]))
            self.driven_since_good = 0.0
        return inliers

    def _correction_due(self, stamp: float, odom: XYA) -> bool:
        if self.last_correction is None:
            return True
        then, before = self.last_correction
        p = self.params
        return (
            math.hypot(odom[0] - before[0], odom[1] - before[1]) >= p.correct_distance
            or abs(wrap_angle(odom[2] - before[2])) >= p.correct_angle
            or stamp - then >= p.correct_interval - 1e-9  # (stamps are multiples of 1/30 s)
        )

    def step(self, stamp: float, scan: LaserScan, odom: XYA) -> Estimate:
        """Handle one scan and the odometry reading of its tick."""
        previous, self.odom = self.odom, odom
        if previous is not None and self.status != "initializing":
            self.driven_since_good += math.hypot(odom[0] - previous[0], odom[1] - previous[1])
            self.mu, self.sigma = ekf.predict(
                self.mu, self.sigma, previous, odom, self.params.motion
            )
        if self.status == "tracking" and not self._correction_due(stamp, odom):
            return Estimate(stamp, self.mu.copy(), self.sigma.copy(), self.status)
        points, beams = scan_points(
            scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
        )
        if self.status != "tracking":
            found = self._search(scan, points, stamp, odom)
            if found is None:
                if self.status == "initializing" and self.last_search is not None:
                    self.mu = np.array(self.last_search.pose)  # the best guess, not trusted
                return Estimate(stamp, self.mu.copy(), self.sigma.copy(), self.status)
            self._start_tracking(found)
        self.last_correction = (stamp, odom)
        self.corrections += 1
        obs = observe(
            points,
            beams,
            len(scan.ranges),
            scan.angle_min,
            scan.angle_increment,
            self.params.features,
            self.params.observations,
        )
        lines = self._fuse_lines(obs)
        matched = self._fuse_points(obs)
        inliers = self._check(scan, points, stamp)
        debug = {
            "lines": obs.line_segments.tolist(),
            "corners": [
                [float(p[0]), float(p[1]), str(k), int(j)]
                for p, k, j in zip(obs.points, obs.kinds, matched, strict=True)
            ],
        }
        return Estimate(
            stamp,
            self.mu.copy(),
            self.sigma.copy(),
            self.status,
            matched_lines=int((lines >= 0).sum()),
            matched_points=int((matched >= 0).sum()),
            inliers=inliers,
            corrected=True,
            debug=debug,
        )

    def state(self) -> dict[str, Any]:
        last = self.last_search
        return {
            "status": self.status,
            "landmarks": {"lines": len(self.landmarks.lines), "corners": self.landmarks.count},
            "searches": self.searches,
            "last_search_ms": round(self.search_ms, 1),
            "last_search": None
            if last is None
            else {
                "pose": list(last.pose),
                "fit": round(last.fit, 3),
                "runner_up": round(last.runner_up, 3),
                "confident": last.confident,
                "candidates": last.candidates,
            },
            "times_lost": self.times_lost,
            "corrections": self.corrections,
        }
