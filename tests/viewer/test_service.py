"""The viewer over real Zenoh and HTTP in this process: router, sim, viewer, a client."""

from __future__ import annotations

import contextlib
import json
import threading
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest
import zenoh

from common.keys import Keys
from common.messages import Event, Odometry, Pose, encode
from common.session import SessionOptions
from pico.stack import alive_services, free_port
from services.sim.service import SimService
from services.viewer.service import ViewerService
from tests.conftest import wait_until
from tests.viewer.test_replay import frames
from worlds import load_world

KEYS = Keys()


def fetch(port, route, limit=None):
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{route}", timeout=5) as response:
        return response.headers.get("Content-Type"), response.read(
            limit
        ) if limit else response.read()


def test_the_viewer_serves_both_views_the_states_and_snapshots_at_a_cabinet(
    router, client, tmp_path
):
    world = load_world("hospital")
    options = SessionOptions(connect=(router,))
    port = free_port()
    sim = SimService(options, world=world, clock="realtime")
    viewer = ViewerService(options, world=world, http=("127.0.0.1", port), snapshots=tmp_path)
    threads = [threading.Thread(target=s.serve, daemon=True) for s in (sim, viewer)]
    for thread in threads:
        thread.start()
    try:
        wait_until(lambda: {"sim", "viewer"} <= alive_services(client, KEYS), what="the tokens")
        wait_until(
            lambda: viewer.skipped_draws >= 3 and viewer.live.scene().truth is not None,
            what="the viewer's loop",
        )
        assert viewer.frames == 0  # nobody watched: nothing drawn, nothing encoded
        kind, png = fetch(port, "/frame.png")  # a page asks: the views are drawn for it
        assert viewer.frames >= 1
        image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert kind == "image/png" and image.shape == (
            viewer.frame.size[1],
            viewer.frame.size[0],
            3,
        )
        col, row = viewer.frame.px(np.array([0.0, 2.0]))  # on the west wall
        assert max(image[row, col]) < 80
        kind, page = fetch(port, "/")
        assert kind.startswith("text/html") and b"/stream.mjpg" in page and b"http" not in page
        wait_until(
            lambda: "sim" in json.loads(fetch(port, "/state.json")[1])["services"], what="states"
        )
        states = json.loads(fetch(port, "/state.json")[1])
        assert "sim" in states["alive"] and states["services"]["sim"]["world"] == "hospital"
        kind, chunk = fetch(port, "/stream.mjpg", limit=64)
        assert kind.startswith("multipart/x-mixed-replace") and chunk.startswith(b"--frame")
        with pytest.raises(urllib.error.HTTPError, match="404"):
            fetch(port, "/nothing")
        event = Event(stamp=3.0, kind="reached", text="I arrived at cabinet 2", data={"cabinet": 2})
        client.put(KEYS.event("reached"), encode(event))
        wait_until(lambda: len(list(tmp_path.glob("*.png"))) == 2, what="the snapshot pair")
        assert sorted(p.name for p in tmp_path.glob("*.png")) == [
            "cabinet2_t0003.00_map.png",
            "cabinet2_t0003.00_pov.png",
        ]
        sim.stop()
        threads[0].join(5)
        sim.close()  # its token goes: the viewer's liveliness list follows
        wait_until(
            lambda: "sim" not in json.loads(fetch(port, "/state.json")[1])["alive"],
            what="the sim gone from the alive list",
        )
        assert "viewer" in json.loads(fetch(port, "/state.json")[1])["alive"]
    finally:
        for service in (sim, viewer):
            service.stop()
        for thread in threads:
            thread.join(5)
        for service in (sim, viewer):
            with contextlib.suppress(zenoh.ZError):  # (the sim may be closed already)
                service.close()


def test_the_video_waits_for_late_messages_however_long_the_stack_falls_quiet(
    router, tmp_path, monkeypatch
):
    # in lockstep the whole stack falls quiet while it waits for one slow service, whose
    # messages for the ticks before then come later: the video must still show them
    world = load_world("hospital")
    assert world.sim.start is not None
    x, y = world.sim.start.x, world.sim.start.y
    stamps = [round(0.1 * k, 1) for k in range(41)]  # 4 s of simulated time
    truths = {t: Pose(stamp=t, x=x + 0.3 * t, y=y, a=0.0) for t in stamps}
    odoms = {t: Odometry(seq=k, stamp=t, x=0.3 * t, y=0.0, a=0.0) for k, t in enumerate(stamps)}
    clock = [1000.0]  # the viewer's wall clock, moved on by hand: no sleeping
    monkeypatch.setattr("services.viewer.service.time.monotonic", lambda: clock[0])

    def video_of(name, batches):
        viewer = ViewerService(
            SessionOptions(connect=(router,)), world=world, video=tmp_path / f"{name}.mp4"
        )
        try:
            for batch, wall_s in batches:
                for kind, message in batch:
                    viewer._receiver(kind)(message)
                clock[0] += wall_s
                viewer.draw()
        finally:
            viewer.close()
        return frames(tmp_path / f"{name}.mp4")

    def messages(ts):
        return [m for t in ts for m in (("odom", odoms[t]), ("truth", truths[t]))]

    steady = video_of("steady", [(messages([t]), 0.05) for t in stamps])
    early = [m for m in messages(stamps[:11]) if m[1] is not truths[0.5]]
    late = video_of(
        "late",
        [(early, 0.05), ([], 3.0), ([("truth", truths[0.5])], 0.05), (messages(stamps[11:]), 0.05)],
    )
    assert len(late) == len(steady) >= 39  # 10 frames per simulated second, give or take an end
    assert steady[3].tobytes() != steady[10].tobytes()  # the robot moves from frame to frame
    different = [k for k, (a, b) in enumerate(zip(steady, late, strict=True)) if not (a == b).all()]
    assert different == []
