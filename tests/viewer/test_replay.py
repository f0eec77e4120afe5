"""A short mission recorded with ``pico run --record``: its messages drawn again check out at
the pixels, and replayed into a fresh viewer they give the live run's video and snapshots,
frame for frame."""

from __future__ import annotations

import json
import math
import threading

import av
import cv2
import msgpack
import numpy as np
from mcap.reader import make_reader

from common import messages
from common.keys import Keys, topic_of
from common.render import ESTIMATE, PATH, SCAN, MapFrame, render_map, render_pov
from common.session import SessionOptions
from pico.cli import main
from pico.foxglove_bridge import from_json
from pico.stack import alive_services
from services.viewer.service import ViewerConfig, ViewerService
from services.viewer.timeline import SceneState
from tests.conftest import wait_until
from worlds import load_world

HOSPITAL = load_world("hospital")


def frames(path):
    video, out = cv2.VideoCapture(str(path)), []
    while True:
        ok, image = video.read()
        if not ok:
            return out
        out.append(image)


def images(folder):
    return {p.name: cv2.imread(str(p)) for p in sorted(folder.glob("*.png"))}


def recorded_messages(recording):
    """(kind, message) in the order they were recorded, for the keys with a message type."""
    with recording.open("rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            kind = channel.topic.removeprefix("pico/")
            topic = topic_of(kind)
            if topic is not None and topic.key == kind:  # a data key (events left out)
                payload = msgpack.packb(from_json(json.loads(message.data)))
                yield kind, messages.decode(payload, topic.model)


def test_views_drawn_from_recorded_messages_show_the_robot_path_and_walls(recorded_run):
    _, recording = recorded_run
    state, truths = SceneState(HOSPITAL), {}
    for kind, message in recorded_messages(recording):
        if getattr(message, "stamp", 0.0) > 4.0:  # on the way to cabinet 0
            break
        state.apply(kind, message)
        if kind == "truth":
            truths[message.stamp] = message
    scene = state.scene()
    viewer_frame = MapFrame.around(HOSPITAL, ViewerConfig().width_px)
    image = render_map(scene, viewer_frame)

    def pixel(xy):
        col, row = viewer_frame.px(np.array(xy))
        return tuple(int(v) for v in image[row, col])

    assert scene.status == "tracking" and scene.path is not None
    x, y, _ = scene.estimate
    truth = truths[state.latest["pose"].stamp]  # the truth of the estimate's tick
    assert math.hypot(x - truth.x, y - truth.y) < 0.03
    assert pixel((x, y)) == ESTIMATE  # the robot's centre
    legs = np.hstack([scene.path[:-1], scene.path[1:]])
    a, b = max(legs, key=lambda leg: math.hypot(*(leg[2:] - leg[:2]))).reshape(2, 2)
    middle = (a + b) / 2
    assert math.hypot(*(middle - (x, y))) > 0.3  # (clear of the robot's drawing)
    assert pixel(middle) == PATH
    assert max(pixel((0.0, 2.0))) < 80  # the hospital's west wall
    pov = render_pov(scene)
    assert (pov == SCAN).all(axis=2).sum() > 100  # the scan, drawn around the robot


def test_a_replayed_recording_gives_the_live_runs_frames(recorded_run, router, client, tmp_path):
    live, recording = recorded_run
    again = tmp_path / "replayed"
    viewer = ViewerService(
        SessionOptions(connect=(router,)),
        world=HOSPITAL,
        snapshots=again,
        video=again / "run.mp4",
    )
    thread = threading.Thread(target=viewer.serve, daemon=True)
    thread.start()
    try:
        wait_until(lambda: "viewer" in alive_services(client, Keys()), what="the viewer")
        assert main(["replay", str(recording), "--speed", "2", "--endpoint", router]) == 0
    finally:
        viewer.stop()
        thread.join(5)
        viewer.close()  # draws what is still queued
    shots, replayed_shots = images(live), images(again)
    assert len(shots) == 2 and shots.keys() == replayed_shots.keys()  # one pair, cabinet 0
    for name, image in shots.items():
        assert np.array_equal(image, replayed_shots[name]), name
    with av.open(str(live / "run.mp4")) as container:  # what browsers play inline
        (stream,) = container.streams.video
        assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
    video, replayed = frames(live / "run.mp4"), frames(again / "run.mp4")
    assert len(video) >= 50  # 10 frames per simulated second
    assert video[0].tobytes() != video[-1].tobytes()  # the robot moved between them
    assert len(replayed) == len(video)
    different = [
        k
        for k, (a, b) in enumerate(zip(video, replayed, strict=True))
        if a.tobytes() != b.tobytes()
    ]
    assert not different, f"frames {different[:5]} differ"
