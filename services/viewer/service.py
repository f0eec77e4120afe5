"""The viewer's shell: subscribes to everything, draws both views, serves them over HTTP.

``python -m services.viewer --http 127.0.0.1:8080 [--world W] [--snapshots DIR]``. It only
listens and queries states; it never publishes a command. Pages (no external scripts or fonts):

- ``/``: both views, refreshed from ``/stream.mjpg``, and a panel with every service's state
  (from ``<ns>/*/state``) and liveliness, polled from ``/state.json``;
- ``/frame.png``: the latest world-map view; ``/pov.png``: the point of view;
- ``/stream.mjpg``: both views side by side as an MJPEG stream.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zenoh
from pydantic import Field

from common.config import StrictModel
from common.features import scan_points
from common.geometry import compose, relative
from common.messages import (
    Event,
    Goal,
    Grid,
    MessageError,
    Odometry,
    Pose,
    PoseEstimate,
    Scan,
    unpack_map,
)
from common.messages import Path as PathMessage
from common.service import SERVICE_NAMES, Service
from common.session import SessionOptions
from common.world import World, load_world
from services.viewer.render import MapFrame, Scene, render_map, render_pov, side_by_side
from worlds import DEFAULT_WORLD

PAGE = (Path(__file__).with_name("page.html")).read_bytes()  # no external scripts or fonts


class ViewerConfig(StrictModel):
    fps: float = Field(10.0, gt=0, le=30)  # drawing rate, wall clock
    width_px: int = Field(720, ge=200, le=2000)  # the world map's width
    state_every_s: float = Field(1.0, gt=0)  # how often the states are asked for


class ViewerService(Service):
    name = "viewer"
    description = "PICO viewer: the world map and PICO's point of view, over HTTP."
    Config = ViewerConfig

    def __init__(
        self,
        options: SessionOptions,
        config: ViewerConfig | None = None,
        *,
        world: World,
        http: tuple[str, int] | None = None,
        snapshots: Path | None = None,
        video: Path | None = None,
    ) -> None:
        super().__init__(options, config)
        self.settings: ViewerConfig = self.config  # type: ignore[assignment]
        self.world = world
        self.frame = MapFrame.around(world, self.settings.width_px)
        self.scene = Scene(world=world)
        self.snapshots = snapshots
        if snapshots is not None:
            snapshots.mkdir(parents=True, exist_ok=True)
        self.video: cv2.VideoWriter | None = None
        if video is not None:
            video.parent.mkdir(parents=True, exist_ok=True)
            fourcc = cv2.VideoWriter.fourcc(*"mp4v")
            self.video = cv2.VideoWriter(str(video), fourcc, self.settings.fps, self.frame.size)
            if not self.video.isOpened():
                raise ValueError(f"--video: cannot write {video}")
        self.wake = threading.Event()  # a reached event: draw (and snapshot) now
        k = self.keys
        self.scans = self.subscribe(k.scan, Scan)
        self.odoms = self.subscribe(k.odom, Odometry)
        self.truths = self.subscribe(k.truth, Pose)
        self.poses = self.subscribe(k.pose, PoseEstimate)
        self.grids = self.subscribe(k.grid, Grid)
        self.paths = self.subscribe(k.path, PathMessage)
        self.goals = self.subscribe(k.goal, Goal)
        self.reached: list[Event] = []
        self._reached_lock = threading.Lock()
        self.subscribe(k.event("reached"), Event, on_message=self._on_reached)
        self.debug: dict[str, dict[str, Any]] = {}
        for service, topic in (
            ("localizer", "features"),
            ("controller", "fields"),
            ("supervisor", "fsm"),
        ):
            self._declared.append(
                self.session.declare_subscriber(
                    k.debug(service, topic), self._debug_callback(service)
                )
            )
        self.anchor: tuple[Pose, Pose] | None = None  # (estimate, odometry) where tracking began
        self.views: tuple[bytes, bytes] | None = None  # (map PNG, combined JPEG)
        self.map_image: np.ndarray | None = None
        self.pov_image: np.ndarray | None = None
        self.frames = 0
        self.snapshots_taken = 0
        self.states: dict[str, Any] = {"services": {}, "alive": []}
        self._views_lock = threading.Condition()
        self.http: ThreadingHTTPServer | None = None
        if http is not None:
            self.http = ThreadingHTTPServer(http, self._handler())
            self.http.daemon_threads = True
            threading.Thread(target=self.http.serve_forever, daemon=True).start()

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--http", default="127.0.0.1:8080", help="HOST:PORT to serve on")
        parser.add_argument("--world", default=DEFAULT_WORLD, help="the map to draw")
        parser.add_argument("--snapshots", type=Path, help="save both views at each cabinet here")
        parser.add_argument("--video", type=Path, help="record the world map to this MP4 file")

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: StrictModel
    ) -> Service:
        host, _, port = args.http.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--http: '{args.http}' is not HOST:PORT")
        return cls(
            options,
            config,  # type: ignore[arg-type]
            world=load_world(args.world),
            http=(host, int(port)),
            snapshots=args.snapshots,
            video=args.video,
        )

    # --- inputs ---------------------------------------------------------------------------
    def _debug_callback(self, service: str) -> Any:
        def callback(sample: zenoh.Sample) -> None:
            try:
                self.debug[service] = unpack_map(sample.payload.to_bytes())
            except MessageError as exc:
                self.reject(self.keys.debug(service, "*"), str(exc))

        return callback

    def _on_reached(self, event: Event) -> None:
        with self._reached_lock:
            self.reached.append(event)
        self.wake.set()

    def _update_scene(self) -> None:
        scene = self.scene
        scan, odom, pose = self.scans.get(), self.odoms.get(), self.poses.get()
        truth, grid, path, goal = (
            self.truths.get(),
            self.grids.get(),
            self.paths.get(),
            self.goals.get(),
        )
        if scan is not None:
            scene.scan_points = scan_points(
                scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
            )[0]
            scene.stamp = scan.stamp
        if pose is not None:
            scene.estimate, scene.status = (pose.x, pose.y, pose.a), pose.status
            if self.anchor is None and pose.status == "tracking" and odom is not None:
                self.anchor = ((pose.x, pose.y, pose.a), (odom.x, odom.y, odom.a))
        if odom is not None and self.anchor is not None:
            estimate, odometry = self.anchor
            scene.odometry = compose(estimate, relative(odometry, (odom.x, odom.y, odom.a)))
        if truth is not None:
            scene.truth = (truth.x, truth.y, truth.a)
        if grid is not None:
            scene.occupancy = grid.occupancy
            scene.grid_origin, scene.grid_resolution = (
                (grid.origin_x, grid.origin_y),
                grid.resolution,
            )
        scene.path = None if path is None or len(path.points) < 2 else path.points
        scene.goal = None if goal is None else (goal.x, goal.y, goal.a)
        scene.features = self.debug.get("localizer", {})
        scene.fields = self.debug.get("controller", {})
        supervisor = self.debug.get("supervisor", {})
        scene.state = str(supervisor.get("state", ""))

    def _ask_states(self) -> None:
        states: dict[str, Any] = {}
        for reply in self.session.get(self.keys.all_states, timeout=0.5):
            if reply.ok is None:
                continue
            try:
                data = unpack_map(reply.ok.payload.to_bytes())
            except MessageError:
                continue
            states[str(data.get("service", reply.ok.key_expr))] = data
        alive = []
        for reply in self.session.liveliness().get(self.keys.all_alive, timeout=0.5):
            if reply.ok is not None:
                alive.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        supervisor = states.get("supervisor", {})
        if isinstance(supervisor.get("queue"), list):
            self.scene.queue = [int(c) for c in supervisor["queue"]]
        with self._views_lock:
            self.states = {"services": states, "alive": sorted(alive), "known": list(SERVICE_NAMES)}

    # --- loop -------------------------------------------------------------------------------
    def draw(self) -> None:
        """Render both views from the newest inputs, keep them encoded for the web page."""
        self._update_scene()
        world_map, pov = render_map(self.scene, self.frame), render_pov(self.scene)
        ok_png, png = cv2.imencode(".png", world_map)
        ok_jpg, jpg = cv2.imencode(
            ".jpg", side_by_side(world_map, pov), [cv2.IMWRITE_JPEG_QUALITY, 80]
        )
        if self.video is not None:
            self.video.write(world_map)
        with self._views_lock:
            self.map_image, self.pov_image = world_map, pov
            if ok_png and ok_jpg:
                self.views = (png.tobytes(), jpg.tobytes())
            self.frames += 1
            self._views_lock.notify_all()
        with self._reached_lock:
            reached, self.reached = self.reached, []
        for event in reached:
            self._snapshot(event, world_map, pov)

    def _snapshot(self, event: Event, world_map: np.ndarray, pov: np.ndarray) -> None:
        if self.snapshots is None:
            return
        cabinet = event.data.get("cabinet", "x")
        stem = self.snapshots / f"cabinet{cabinet}_t{event.stamp:07.2f}"
        cv2.imwrite(f"{stem}_map.png", world_map)
        cv2.imwrite(f"{stem}_pov.png", pov)
        self.snapshots_taken += 1

    def run(self) -> None:
        period = 1.0 / self.settings.fps
        next_state = 0.0
        while not self.stopping.is_set():
            self.wake.wait(period)
            self.wake.clear()
            try:
                if time.monotonic() >= next_state:
                    next_state = time.monotonic() + self.settings.state_every_s
                    self._ask_states()
                self.draw()
            except Exception as exc:  # a drawing bug must not take the viewer down
                self.errors += 1
                self.log.warning("draw", f"drawing failed: {type(exc).__name__}: {exc}")

    def close(self) -> None:
        if self.video is not None:
            self.video.release()
        if self.http is not None:
            self.http.shutdown()
            self.http.server_close()
        super().close()

    def state(self) -> dict[str, Any]:
        address = None
        if self.http is not None:
            host, port = self.http.server_address[:2]
            address = f"{host!s}:{port}"
        return {
            **super().state(),
            "http": address,
            "frames": self.frames,
            "snapshots": self.snapshots_taken,
            "world": self.world.name,
        }

    # --- HTTP -------------------------------------------------------------------------------
    def _handler(self) -> type[BaseHTTPRequestHandler]:
        viewer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:
                return

            def _send(self, body: bytes, kind: str) -> None:
                self.send_response(200)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:
                route = self.path.split("?")[0]
                if route == "/":
                    self._send(PAGE, "text/html; charset=utf-8")
                elif route in ("/frame.png", "/pov.png"):
                    with viewer._views_lock:
                        image = viewer.map_image if route == "/frame.png" else viewer.pov_image
                    if image is None:
                        self.send_error(503, "no frame yet")
                        return
                    self._send(cv2.imencode(".png", image)[1].tobytes(), "image/png")
                elif route == "/state.json":
                    with viewer._views_lock:
                        body = json.dumps(viewer.states, default=str).encode()
                    self._send(body, "application/json")
                elif route == "/stream.mjpg":
                    self._stream()
                else:
                    self.send_error(404, "not here: try /, /frame.png, /pov.png, /stream.mjpg")

            def _stream(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                seen = [-1]

                def fresh() -> bool:
                    return viewer.frames != seen[0]

                try:
                    while not viewer.stopping.is_set():
                        with viewer._views_lock:
                            viewer._views_lock.wait_for(fresh, timeout=1.0)
                            seen[0], views = viewer.frames, viewer.views
                        if views is None:
                            continue
                        jpg = views[1]
                        self.wfile.write(
                            b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                            + str(len(jpg)).encode() + b"\r\n\r\n" + jpg + b"\r\n"
                        )  # fmt: skip
                except (BrokenPipeError, ConnectionResetError):
                    return

        return Handler
