"""The viewer's shell: subscribes to everything, draws both views, serves them over HTTP.

``python -m services.viewer --http 127.0.0.1:8080 [--world W] [--snapshots DIR]``. It only
listens and queries states; it never publishes a command. Pages (no external scripts or fonts):

- ``/``: both views, refreshed from ``/stream.mjpg``, and a panel with every service's state
  (from ``<ns>/*/state``) and liveliness, polled from ``/state.json``;
- ``/frame.png``: the latest world-map view; ``/pov.png``: the point of view;
- ``/stream.mjpg``: both views side by side as an MJPEG stream.

The live page shows the newest of everything. The video (``--video``, ``video_fps`` frames per
second of *simulated* time, so it plays at the robot's speed) and the snapshots (``--snapshots``,
at each ``reached`` event) are drawn on the ``Timeline`` instead: each frame shows exactly the
messages stamped up to its time, so a replayed recording gives the same frames as the live run.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
import time
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np
import zenoh
from pydantic import Field

from common.config import StrictModel
from common.keys import TOPICS
from common.messages import (
    Event,
    MessageError,
    unpack_map,
)
from common.render import MapFrame, render_map, render_pov, side_by_side
from common.roster import SERVICES
from common.service import Service
from common.session import SessionOptions
from common.world import World
from services.viewer.timeline import KINDS, SceneState, Timeline
from services.viewer.video import VideoFile
from worlds import DEFAULT_WORLD, load_world

LINK_TIMEOUT_S = 10.0  # the longest the viewer waits for its links to the services (peers)
VIEW_TOPICS = ("map", "pov")  # <ns>/debug/viewer/<topic>: the live views as JPEG, when wanted
PAGE = (Path(__file__).with_name("page.html")).read_bytes()  # no external scripts or fonts


class ViewerConfig(StrictModel):
    fps: float = Field(10.0, gt=0, le=30)  # the live page's drawing rate, wall clock
    video_fps: float = Field(10.0, gt=0, le=30)  # video frames per second of simulated time
    lag_s: float = Field(2.0, ge=0)  # simulated time the video and snapshots stay behind ...
    lag_wall_s: float = Field(2.0, ge=0)  # ... and wall time (a starved viewer hears late)
    width_px: int = Field(720, ge=200, le=2000)  # the world map's width
    state_every_s: float = Field(1.0, gt=0)  # how often the states are asked for
    watch_s: float = Field(2.0, gt=0)  # the live views are drawn this long after a page asks


class ViewerService(Service[ViewerConfig]):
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
        # the port first: a port in use fails here, before a Zenoh session is open
        self.http: ThreadingHTTPServer | None = None
        if http is not None:
            self.http = ThreadingHTTPServer(http, self._handler())
            self.http.daemon_threads = True
        super().__init__(options, config)
        self.world = world
        self.frame = MapFrame.around(world, self.config.width_px)
        self._open_outputs(snapshots, video)
        self.live = SceneState(world)  # the newest of everything: the live page
        self.timeline = Timeline()  # in simulated time: the video and the snapshots
        self._newest_seen: deque[tuple[float, float]] = deque()  # (wall time, newest stamp)
        self.timed = SceneState(world)
        self.next_frame: float | None = None  # the simulated time of the next video frame
        self.video_frames = 0
        self._inbox: list[tuple[str, Any]] = []
        self._inbox_lock = threading.Lock()
        self._subscribe_inputs()
        self.views: bytes | None = None  # both live views side by side, JPEG
        self.map_image: np.ndarray | None = None
        self.pov_image: np.ndarray | None = None
        self.frames = 0
        self.skipped_draws = 0  # live frames not drawn: nobody watched
        self._watch_until = 0.0  # monotonic time until which a page wants the live views
        self.snapshots_taken = 0
        self.states: dict[str, Any] = {"services": {}, "alive": []}
        self._views_lock = threading.Condition()
        self._alive: set[str] = set()  # the services whose liveliness token is up
        self._declared.append(
            self.session.liveliness().declare_subscriber(
                self.keys.all_alive, self._on_token, history=True
            )
        )
        if self.http is not None:
            threading.Thread(target=self.http.serve_forever, daemon=True).start()

    def _open_outputs(self, snapshots: Path | None, video: Path | None) -> None:
        """The snapshots' directory and the video file, when asked for (their directories made
        if missing); a video the writer cannot open is a ValueError naming ``--video``."""
        self.snapshots = snapshots
        if snapshots is not None:
            snapshots.mkdir(parents=True, exist_ok=True)
        self.video: VideoFile | None = None
        if video is not None:
            video.parent.mkdir(parents=True, exist_ok=True)
            try:
                self.video = VideoFile(video, self.config.video_fps, self.frame.size)
            except ValueError as exc:
                raise ValueError(f"--video: {exc}") from None

    def _subscribe_inputs(self) -> None:
        """Listen to everything the views show: the stack's messages, and the debug maps of the
        localizer (features), the controller (fields) and the supervisor (its state machine).
        They go to the inbox (``_receiver``), so it must exist before this."""
        k = self.keys
        for data in TOPICS:
            if data.key in KINDS:  # the data keys the views show
                self.subscribe(k.of(data.key), data.model, on_message=self._receiver(data.key))
        self.subscribe(k.event("reached"), Event, on_message=self._receiver("reached"))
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

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--http", default="127.0.0.1:8080", help="HOST:PORT to serve on")
        parser.add_argument("--world", default=DEFAULT_WORLD, help="the map to draw")
        parser.add_argument("--snapshots", type=Path, help="save both views at each cabinet here")
        parser.add_argument("--video", type=Path, help="record the world map to this MP4 file")

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, options: SessionOptions, config: ViewerConfig
    ) -> Service[ViewerConfig]:
        host, _, port = args.http.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--http: '{args.http}' is not HOST:PORT")
        return cls(
            options,
            config,
            world=load_world(args.world),
            http=(host, int(port)),
            snapshots=args.snapshots,
            video=args.video,
        )

    # --- inputs ---------------------------------------------------------------------------
    def _receiver(self, kind: str) -> Any:
        def receive(message: Any) -> None:
            with self._inbox_lock:
                self._inbox.append((kind, message))

        return receive

    def _debug_callback(self, service: str) -> Any:
        receive = self._receiver(f"debug/{service}")

        def callback(sample: zenoh.Sample) -> None:
            try:
                receive(unpack_map(sample.payload.to_bytes()))
            except MessageError as exc:
                self.reject(self.keys.debug(service, "*"), str(exc))

        return callback

    def _take_inputs(self) -> None:
        """Fold what arrived into the live scene, and queue it on the timeline."""
        with self._inbox_lock:
            inbox, self._inbox = self._inbox, []
        for kind, message in inbox:
            last_odom = self.live.latest.get("odom")
            if kind == "odom" and last_odom is not None and message.seq < last_odom.seq:
                self._follow_timeline(flush=True)  # the simulator restarted: time begins again
                self.timeline.clear()
                self._newest_seen.clear()
                self.next_frame = None
                self.live, self.timed = SceneState(self.world), SceneState(self.world)
            self.live.apply(kind, message)
            self.timeline.add(kind, message)

    def _follow_timeline(self, flush: bool) -> None:
        """Draw the video frames and snapshots whose simulated time has come: frame t once
        messages ``lag_s`` past t have arrived (or, with ``flush``, everything queued)."""
        timeline = self.timeline
        horizon = timeline.newest if flush else self._settled(timeline.newest)
        period = 1.0 / self.config.video_fps
        while True:
            upcoming = timeline.next_stamp()
            if self.next_frame is None and upcoming is not None:
                self.next_frame = math.ceil(upcoming / period - 1e-9) * period
            frame = self.next_frame
            if frame is not None and frame <= horizon and (upcoming is None or upcoming > frame):
                if self.video is not None:
                    self.video.write(render_map(self.timed.scene(), self.frame))
                    self.video_frames += 1
                self.next_frame = frame + period
            elif upcoming is not None and upcoming <= horizon:
                for _, kind, message in timeline.pop_until(upcoming):
                    self.timed.apply(kind, message)
                    if kind == "reached":
                        self._snapshot(message)
            else:
                return

    def _settled(self, newest: float) -> float:
        """The stamp up to which every message should be in: ``lag_s`` of simulated time before
        the newest, and no later than the newest stamp of ``lag_wall_s`` of wall time ago (at
        ten times real time two simulated seconds are 0.2 s of wall time, less than a busy
        service may fall behind)."""
        now, seen = time.monotonic(), self._newest_seen
        seen.append((now, newest))
        while len(seen) > 1 and seen[1][0] <= now - self.config.lag_wall_s:
            seen.popleft()
        then = seen[0][1] if seen[0][0] <= now - self.config.lag_wall_s else -math.inf
        return min(newest - self.config.lag_s, then)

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
        with self._views_lock:
            alive = sorted(self._alive)
            self.states = {"services": states, "alive": alive, "known": list(SERVICES)}

    def _on_token(self, sample: zenoh.Sample) -> None:
        """A liveliness token came or went. Kept by a subscriber, not asked for with each state
        query: a query under load can miss a token that has been up all along."""
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._views_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(name)
            else:
                self._alive.discard(name)

    # --- loop -------------------------------------------------------------------------------
    def watch(self) -> None:
        """A page wants the live views: draw them for ``watch_s`` from now."""
        self._watch_until = time.monotonic() + self.config.watch_s

    def watched(self) -> bool:
        """Whether anyone looks at the live views: a page lately, or a subscriber of the views
        (``<ns>/debug/viewer/map`` and ``pov``, JPEG, e.g. a Foxglove bridge)."""
        return time.monotonic() < self._watch_until or any(map(self.debug_wanted, VIEW_TOPICS))

    def draw(self) -> None:
        """Take the new inputs; if anyone watches, render both live views for the page and the
        views' subscribers; then whatever the timeline has made due (video, snapshots)."""
        self._take_inputs()
        if self.watched():
            self._draw_live()
        else:
            self.skipped_draws += 1
        # no flush while the run goes on: in lockstep the whole stack falls quiet while it
        # waits for one slow service, whose messages for the ticks before then are still to
        # come (``close`` draws the rest)
        self._follow_timeline(flush=False)

    def _draw_live(self) -> None:
        scene = self.live.scene()
        world_map, pov = render_map(scene, self.frame), render_pov(scene)
        quality = [cv2.IMWRITE_JPEG_QUALITY, 80]
        ok, jpg = cv2.imencode(".jpg", side_by_side(world_map, pov), quality)
        with self._views_lock:
            self.map_image, self.pov_image = world_map, pov
            if ok:
                self.views = jpg.tobytes()
            self.frames += 1
            self._views_lock.notify_all()
        stamp = self.live.latest["odom"].stamp if "odom" in self.live.latest else 0.0
        for topic, image in zip(VIEW_TOPICS, (world_map, pov), strict=True):
            if self.debug_wanted(topic):
                ok, view = cv2.imencode(".jpg", image, quality)
                if ok:
                    self.publish_debug(
                        topic, {"stamp": stamp, "format": "jpeg", "data": view.tobytes()}
                    )

    def wait_for_frame(self, timeout: float = 2.0) -> bool:
        """Ask for the live views and wait until a frame drawn after now is there."""
        self.watch()
        with self._views_lock:
            seen = self.frames
            return self._views_lock.wait_for(lambda: self.frames > seen, timeout=timeout)

    def _snapshot(self, event: Event) -> None:
        """Both views at the tick of a ``reached`` event."""
        if self.snapshots is None:
            return
        scene = self.timed.scene()
        cabinet = event.data.get("cabinet", "x")
        stem = self.snapshots / f"cabinet{cabinet}_t{event.stamp:07.2f}"
        cv2.imwrite(f"{stem}_map.png", render_map(scene, self.frame))
        cv2.imwrite(f"{stem}_pov.png", render_pov(scene))
        self.snapshots_taken += 1

    def serve(self) -> None:
        """Ask the running services for their states before the viewer says it is up: one
        that answers has taken the viewer's subscriptions too (they went out before the query,
        on the same link), so whoever waits for the viewer's token (``pico run``) knows that
        the video misses none of their messages from then on."""
        self._link_to_services()
        self._ask_states()
        super().serve()

    def _link_to_services(self) -> None:
        """In a stack of peers (``--listen``), wait until the viewer has a direct link to every
        service that answers a state query, for at most ``LINK_TIMEOUT_S``: a peer hears
        another's messages only over a direct link, and a service it is not linked to yet
        (under load that takes a while) would miss the video its first messages, the first
        goal and path among them. A client hears everything through its router."""
        if not self.options.listen:
            return
        deadline = time.monotonic() + LINK_TIMEOUT_S
        while time.monotonic() < deadline:
            repliers = {
                str(reply.replier_id.zid)
                for reply in self.session.get(self.keys.all_states, timeout=0.5)
                if reply.ok is not None and reply.replier_id is not None
            }
            linked = {str(zid) for zid in self.session.info.peers_zid()}
            if repliers - {str(self.session.info.zid())} <= linked:
                return
            time.sleep(0.05)

    def run(self) -> None:
        period = 1.0 / self.config.fps
        next_state = 0.0
        while not self.stopping.is_set():
            self.stopping.wait(period)
            try:
                if time.monotonic() >= next_state:
                    next_state = time.monotonic() + self.config.state_every_s
                    self._ask_states()
                self.draw()
            except Exception as exc:  # a drawing bug must not take the viewer down
                self.errors += 1
                self.log.warning("draw", f"drawing failed: {type(exc).__name__}: {exc}")

    def close(self) -> None:
        self._take_inputs()
        self._follow_timeline(flush=True)
        if self.video is not None:
            self.video.close()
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
            "skipped_draws": self.skipped_draws,
            "video_frames": self.video_frames,
            "snapshots": self.snapshots_taken,
            "world": self.world.name,
        }

    # --- HTTP -------------------------------------------------------------------------------
    def _handler(self) -> type[BaseHTTPRequestHandler]:
        """The HTTP server's request handler class: ``ViewerHandler``, bound to this viewer."""
        viewer = self

        class Handler(ViewerHandler):
            pass

        Handler.viewer = viewer
        return Handler


class ViewerHandler(BaseHTTPRequestHandler):
    """One HTTP request to the viewer (the server makes one per request): the pages of the
    module's docstring, from what ``viewer`` (set by ``ViewerService._handler``) has drawn."""

    viewer: ClassVar[ViewerService]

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
            self._image(route)
        elif route == "/state.json":
            self._states()
        elif route == "/stream.mjpg":
            self._stream()
        else:
            self.send_error(404, "not here: try /, /frame.png, /pov.png, /stream.mjpg")

    def _image(self, route: str) -> None:
        """``/frame.png`` or ``/pov.png``: a live view drawn after the request came (or the
        newest, after a wait of at most 2 s), as PNG; 503 before the first frame."""
        viewer = self.viewer
        viewer.wait_for_frame()
        with viewer._views_lock:
            image = viewer.map_image if route == "/frame.png" else viewer.pov_image
        if image is None:
            self.send_error(503, "no frame yet")
            return
        self._send(cv2.imencode(".png", image)[1].tobytes(), "image/png")

    def _states(self) -> None:
        """``/state.json``: the services' states and liveliness, as last asked for."""
        viewer = self.viewer
        with viewer._views_lock:
            body = json.dumps(viewer.states, default=str).encode()
        self._send(body, "application/json")

    def _stream(self) -> None:
        """``/stream.mjpg``: each new pair of live views as a JPEG part, until the client goes
        or the viewer stops (an open stream keeps the views drawn)."""
        viewer = self.viewer
        self.send_response(200)
        self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        seen = [-1]

        def fresh() -> bool:
            return viewer.frames != seen[0]

        try:
            while not viewer.stopping.is_set():
                viewer.watch()  # an open stream keeps the views drawn
                with viewer._views_lock:
                    viewer._views_lock.wait_for(fresh, timeout=1.0)
                    seen[0], views = viewer.frames, viewer.views
                if views is None:
                    continue
                jpg = views
                self.wfile.write(
                    b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                    + str(len(jpg)).encode() + b"\r\n\r\n" + jpg + b"\r\n"
                )  # fmt: skip
        except (BrokenPipeError, ConnectionResetError):
            return
