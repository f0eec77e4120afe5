"""Foxglove's channels: the conversions by hand-worked geometry, and a recorded mission read back
with the ``mcap`` library (protobuf decoded from the file's own schemas) against the PICO
messages of the same ticks."""

from __future__ import annotations

import base64
import functools
import json
import math
import struct
import threading

import cv2
import msgpack
import numpy as np
import pytest
from foxglove import messages as fox
from mcap.reader import make_reader

from common import messages
from common.geometry import compose, point_segment_distance
from common.keys import Keys, topic_of
from common.session import SessionOptions
from pico import foxglove_messages as fm
from pico import mcap_picture
from pico.cli import main
from pico.foxglove_bridge import WELL_KNOWN, Translator, from_json
from pico.recording import LiveView, summary_rows
from services.sim.service import SimService
from services.viewer.service import ViewerService
from tests.conftest import stop_services, wait_until
from worlds import load_world

KEYS = Keys()


# the protobuf message class of a schema, from its FileDescriptorSet bytes
proto_class = functools.cache(mcap_picture.proto_decoder)


def decoded(message):
    """An SDK message (write-only) as its protobuf form, through its own schema's encoding."""
    schema = type(message).get_schema()
    return proto_class(schema.name, schema.data).FromString(message.encode())


def yaw_of(q) -> float:
    """The yaw of a quaternion about +z, from its rotation matrix (not from the code's formula)."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def test_a_stamp_splits_into_seconds_and_nanoseconds():
    scan = decoded(fm.log_line(12.5, "speak", "hello"))
    assert (scan.timestamp.seconds, scan.timestamp.nanos) == (12, 500_000_000)
    scan = decoded(fm.log_line(1 / 30, "speak", "hello"))
    assert (scan.timestamp.seconds, scan.timestamp.nanos) == (0, 33_333_333)


def test_map_to_odom_by_hand():
    # the estimate: at (2, 1) facing +y; the odometry of that tick: at (1, 0) facing +x. So
    # the odometry frame turned by +90 deg, and its point (1, 0) lands on (2, 1): its origin
    # is one metre back along the map's -y from there, at (2, 0)
    placed = fm.map_to_odom((2.0, 1.0, math.pi / 2), (1.0, 0.0, 0.0))
    assert placed == pytest.approx((2.0, 0.0, math.pi / 2))
    # and in general map -> odom -> base_link composes to the estimate
    rng = np.random.default_rng(1)
    for _ in range(20):
        estimate = (*rng.uniform(-5, 5, 2), rng.uniform(-3, 3))
        odometry = (*rng.uniform(-5, 5, 2), rng.uniform(-3, 3))
        back = compose(fm.map_to_odom(estimate, odometry), odometry)
        assert back[:2] == pytest.approx(estimate[:2])
        assert math.cos(back[2] - estimate[2]) == pytest.approx(1.0)


def test_a_transform_carries_the_yaw_as_a_quaternion():
    for a in (0.0, 0.7, -2.5, math.pi):
        t = decoded(fm.transform("map", "odom", 1.0, (0.3, -0.2, a)))
        assert (t.parent_frame_id, t.child_frame_id) == ("map", "odom")
        assert (t.translation.x, t.translation.y, t.translation.z) == (0.3, -0.2, 0.0)
        assert math.cos(yaw_of(t.rotation) - a) == pytest.approx(1.0)


def grid_message(width: int = 5, height: int = 3) -> messages.Grid:
    occupancy = np.arange(width * height, dtype=np.uint8).reshape(height, width)
    occupancy[2, 4] = 255
    return messages.Grid(
        stamp=2.0, resolution=0.05, origin_x=-1.0, origin_y=0.5, width=width, height=height,
        occupancy=occupancy,
    )  # fmt: skip


def test_a_grid_cell_is_where_foxglove_reads_it():
    grid = grid_message()
    out = decoded(fm.occupancy_grid(grid))
    assert out.frame_id == "map" and out.column_count == 5
    assert (out.pose.position.x, out.pose.position.y) == (-1.0, 0.5)
    for row, col in [(0, 0), (1, 3), (2, 4)]:
        # Foxglove: the cell at (col, row) starts at byte row * row_stride + col * cell_stride
        value = out.data[row * out.row_stride + col * out.cell_stride]
        assert value == grid.occupancy[row, col]
    assert out.fields[0].type == int(fox.PackedElementFieldNumericType.Uint8)


def odometry(seq: int, x: float, y: float, a: float) -> messages.Odometry:
    return messages.Odometry(seq=seq, stamp=seq / 30, x=x, y=y, a=a)


def estimate(seq: int, x: float, y: float, a: float) -> messages.PoseEstimate:
    return messages.PoseEstimate(
        stamp=seq / 30, x=x, y=y, a=a, cov=np.eye(3) * 1e-3, status="tracking", seq=seq
    )


def test_a_late_estimate_is_paired_with_the_odometry_of_its_own_tick():
    translator = Translator(None, lambda topic: True)
    translator.feed("odom", odometry(5, 1.0, 0.0, 0.0))
    translator.feed("odom", odometry(6, 1.5, 0.0, 0.0))  # newer, but not the estimate's tick
    out = {k: decoded(v) for k, v in translator.feed("pose", estimate(5, 2.0, 1.0, math.pi / 2))}
    (placed,) = out["/tf"].transforms
    assert (placed.parent_frame_id, placed.child_frame_id) == ("map", "odom")
    # the hand-worked case above: the odometry of tick 5, not of tick 6
    assert (placed.translation.x, placed.translation.y) == pytest.approx((2.0, 0.0))
    assert out["/pose"].pose.position.x == 2.0


def test_an_estimate_that_overtakes_its_odometry_is_placed_when_that_odometry_comes():
    translator = Translator(None, lambda topic: True)
    translator.feed("odom", odometry(4, 0.5, 0.0, 0.0))
    early = dict(translator.feed("pose", estimate(5, 2.0, 1.0, math.pi / 2)))
    assert "/tf" not in early  # not paired with tick 4's odometry
    out = decoded(dict(translator.feed("odom", odometry(5, 1.0, 0.0, 0.0)))["/tf"])
    by_child = {t.child_frame_id: t for t in out.transforms}
    assert (by_child["odom"].translation.x, by_child["odom"].translation.y) == pytest.approx(
        (2.0, 0.0)
    )
    assert seconds(by_child["odom"].timestamp) == pytest.approx(5 / 30)


def test_before_any_estimate_odom_hangs_where_the_first_truth_puts_it():
    translator = Translator(None, lambda topic: True)
    translator.feed("odom", odometry(0, 0.0, 0.0, 0.0))
    truth = {
        k: decoded(v)
        for k, v in translator.feed("truth", messages.Pose(stamp=0.0, x=3.0, y=4.0, a=1.0))
    }
    (to_truth,) = truth["/tf"].transforms
    assert to_truth.child_frame_id == "truth"
    later = {k: decoded(v) for k, v in translator.feed("odom", odometry(1, 0.1, 0.0, 0.0))}
    by_child = {t.child_frame_id: t for t in later["/tf"].transforms}
    assert (by_child["odom"].translation.x, by_child["odom"].translation.y) == (3.0, 4.0)
    assert by_child["base_link"].translation.x == 0.1


def test_nothing_is_converted_for_a_topic_that_nobody_takes():
    translator = Translator(None, lambda topic: topic != "/map")
    assert translator.feed("grid", grid_message()) == []
    scan = messages.Scan(
        seq=1, stamp=0.1, angle_min=-2.0, angle_max=2.0, angle_increment=4 / 999,
        range_min=0.01, range_max=10.0, ranges=np.ones(1000, dtype=np.float32),
    )  # fmt: skip
    assert [topic for topic, _ in translator.feed("scan", scan)] == ["/scan"]


def test_a_scan_that_no_sink_takes_is_not_decoded_and_one_that_a_file_takes_is(tmp_path):
    import foxglove

    from pico.foxglove_bridge import Bridge

    scan = messages.Scan(
        seq=1, stamp=0.1, angle_min=-2.0, angle_max=2.0, angle_increment=4 / 999,
        range_min=0.01, range_max=10.0, ranges=np.ones(1000, dtype=np.float32),
    )  # fmt: skip
    idle = Bridge(foxglove.Context(), "pico", None)
    idle.handle("pico/scan", messages.encode(scan))
    assert (idle.skipped, idle.logged, idle.dropped) == (1, 0, 0)
    context = foxglove.Context()
    writer = foxglove.open_mcap(tmp_path / "one.mcap", context=context)
    taken = Bridge(context, "pico", None)
    taken.handle("pico/scan", messages.encode(scan))
    taken.handle("pico/scan", b"\xc1")  # not msgpack: dropped and counted
    writer.close()
    assert (taken.skipped, taken.logged, taken.dropped) == (0, 1, 1)
    with (tmp_path / "one.mcap").open("rb") as stream:
        topics = [c.topic for _, c, _ in make_reader(stream).iter_messages()]
    assert sorted(topics) == ["/scan", "pico/scan"]


# --- a recorded mission, read back -------------------------------------------------------------


@pytest.fixture(scope="module")
def recording(recorded_run):
    """PICO's messages and the Foxglove messages of the recorded run, with their log times; the
    Foxglove ones decoded through the schemas that the file itself holds."""
    _, path = recorded_run
    pico: dict[str, list[tuple[int, object]]] = {}
    foxglove: dict[str, list[tuple[int, object]]] = {}
    schemas = {}
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            if channel.topic.startswith("/"):
                decoded = proto_class(schema.name, schema.data).FromString(message.data)
                foxglove.setdefault(channel.topic, []).append((message.log_time, decoded))
                schemas[channel.topic] = schema
                continue
            kind = channel.topic.removeprefix("pico/")
            pico.setdefault("*", []).append((message.log_time, None))  # every PICO message
            topic = topic_of(kind)
            if topic is not None and topic.key == kind:  # a data key (events left out)
                payload = msgpack.packb(from_json(json.loads(message.data)))
                pico.setdefault(kind, []).append(
                    (message.log_time, messages.decode(payload, topic.model))
                )
    return pico, foxglove, schemas


def seconds(stamp) -> float:
    return stamp.seconds + stamp.nanos / 1e9


def test_each_channel_has_foxglove_s_own_schema(recording):
    _, _, schemas = recording
    assert set(schemas) == set(WELL_KNOWN)
    for topic, schema in schemas.items():
        own = WELL_KNOWN[topic](topic + "/check").schema()  # the SDK's schema for that channel
        assert schema.name == own.name and schema.encoding == own.encoding == "protobuf"
        assert schema.data == own.data, topic


def test_laser_scan_ranges_equal_the_scan_of_the_same_tick(recording):
    pico, foxglove, _ = recording
    scans = {round(s.stamp * 1e9): s for _, s in pico["scan"]}
    assert len(foxglove["/scan"]) == len(scans) > 100
    for _, laser in foxglove["/scan"]:
        scan = scans[round(seconds(laser.timestamp) * 1e9)]
        assert laser.frame_id == "base_link"
        assert (laser.start_angle, laser.end_angle) == (scan.angle_min, scan.angle_max)
        assert np.array_equal(np.asarray(laser.ranges, dtype=np.float32), scan.ranges)


def test_the_transform_chain_resolves_to_the_pose_estimate(recording):
    pico, foxglove, _ = recording
    by_edge: dict[tuple[str, str], dict[float, tuple[float, float, float]]] = {}
    for _, message in foxglove["/tf"]:
        for t in message.transforms:
            edge = by_edge.setdefault((t.parent_frame_id, t.child_frame_id), {})
            edge[round(seconds(t.timestamp), 6)] = (
                t.translation.x, t.translation.y, yaw_of(t.rotation)
            )  # fmt: skip
    assert set(by_edge) == {("map", "odom"), ("odom", "base_link"), ("map", "truth")}
    checked = 0
    for _, pose in pico["pose"]:
        at = round(pose.stamp, 6)
        chain = compose(by_edge["map", "odom"][at], by_edge["odom", "base_link"][at])
        assert chain[:2] == pytest.approx((pose.x, pose.y), abs=1e-9)
        assert math.cos(chain[2] - pose.a) == pytest.approx(1.0, abs=1e-12)
        checked += 1
    truths = {round(t.stamp, 6): t for _, t in pico["truth"]}
    for at, (x, y, _) in by_edge["map", "truth"].items():
        assert (x, y) == (truths[at].x, truths[at].y)
    assert checked > 100


def test_the_grid_s_cells_equal_the_mapper_s_grid(recording):
    pico, foxglove, _ = recording
    grids = {round(g.stamp, 6): g for _, g in pico["grid"]}
    assert len(foxglove["/map"]) == len(grids) > 3
    for _, cells in foxglove["/map"]:
        grid = grids[round(seconds(cells.timestamp), 6)]
        assert cells.frame_id == "map" and cells.column_count == grid.width
        assert (cells.pose.position.x, cells.pose.position.y) == (grid.origin_x, grid.origin_y)
        assert cells.cell_size.x == grid.resolution
        back = np.frombuffer(cells.data, dtype=np.uint8).reshape(grid.height, grid.width)
        assert np.array_equal(back, grid.occupancy)


def test_log_times_are_the_simulated_stamps(recording):
    pico, foxglove, _ = recording
    for log_time, scan in pico["scan"]:
        # logged at its stamp, a few ns on behind the other messages of its tick
        assert 0 <= log_time - round(scan.stamp * 1e9) < 100
    times = [t for t, _ in pico["*"]]
    assert len(set(times)) == len(times)  # no two alike: a replay keeps the order of arrival
    # what the Foxglove channels show of a message is logged at that message's time (the
    # viewer's views are on the image channels only)
    shown = {t for topic, channel in foxglove.items() if "/views/" not in topic for t, _ in channel}
    assert shown <= set(times)
    for _, image in foxglove["/views/map"]:  # the viewer ran: its views, drawn as it went
        assert image.format == "jpeg" and image.data[:2] == b"\xff\xd8"
    last_scan = pico["scan"][-1][1].stamp
    assert max(times) / 1e9 == pytest.approx(last_scan, abs=0.05)


def test_the_world_plan_and_log_are_drawn(recording):
    _, foxglove, _ = recording
    (entity,) = foxglove["/world"][0][1].entities
    assert entity.frame_id == "map" and {t.text for t in entity.texts} >= {"0", "1"}
    walls = entity.lines[0]
    assert len(walls.points) > 20
    plans = [m.entities[0] for _, m in foxglove["/plan"]]
    assert any(e.lines and len(e.lines[0].points) >= 2 for e in plans)
    assert any(e.arrows for e in plans)
    assert any("cabinet 0" in m.message for _, m in foxglove["/log"])


def test_info_counts_the_channels(recorded_run):
    _, path = recorded_run
    duration, rows = summary_rows(path)
    counts = {topic: count for topic, _, count in rows}
    assert counts["/scan"] == counts["pico/scan"] > 100
    assert duration == pytest.approx(counts["pico/scan"] / 30, abs=0.2)


# --- live ----------------------------------------------------------------------------------------


def first_message(port: int, topic: str, timeout: float = 10.0) -> tuple[dict, int, object]:
    """A Foxglove WebSocket client (Foxglove's subprotocol): the channel advertised for
    ``topic``, and the log time and decoded form of the first message on it after subscribing."""
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        channels: dict[str, dict] = {}
        while topic not in channels:
            message = json.loads(ws.recv(timeout=5))
            if message["op"] == "advertise":
                channels.update({c["topic"]: c for c in message["channels"]})
        channel = channels[topic]
        subscribe = [{"id": 1, "channelId": channel["id"]}]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subscribe}))
        while True:
            frame = ws.recv(timeout=timeout)
            if isinstance(frame, bytes) and frame[0] == 1:  # opcode 1: message data
                break
    subscription, log_time = struct.unpack_from("<IQ", frame, 1)
    assert subscription == 1
    schema = base64.b64decode(channel["schema"])
    return channel, log_time, proto_class(channel["schemaName"], schema).FromString(frame[13:])


def test_a_foxglove_client_subscribes_to_the_scan_and_decodes_it(router, client):
    """Foxglove's WebSocket protocol against a running simulator: nothing is converted before
    a client subscribes; then a scan arrives that equals the simulator's scan of its tick."""
    scans: dict[int, messages.Scan] = {}

    def on_scan(sample) -> None:
        scan = messages.decode(sample.payload.to_bytes(), messages.Scan)
        scans[scan.seq] = scan

    client.declare_subscriber(KEYS.scan, on_scan)
    sim = SimService(SessionOptions(connect=(router,)), world=load_world("hospital"),
                     clock="realtime", speed=1.0)  # fmt: skip
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    live = LiveView(client, KEYS.namespace, "127.0.0.1", 0, world=load_world("hospital"))
    try:
        wait_until(lambda: len(scans) > 3, what="scans")
        assert not live.bridge.channels["/scan"].has_sinks()  # nobody asked: nothing converted
        wait_until(lambda: live.bridge.skipped > 0, what="a scan left undecoded")
        scan_channel, log_time, laser = first_message(live.port, "/scan")
        assert scan_channel["schemaName"] == "foxglove.LaserScan"
        stamp = seconds(laser.timestamp)
        scan = scans[round(stamp * 30)]
        assert scan.stamp == pytest.approx(stamp, abs=1e-9)
        assert 0 <= log_time - round(scan.stamp * 1e9) < 100
        assert np.array_equal(np.asarray(laser.ranges, dtype=np.float32), scan.ranges)
    finally:
        live.stop()
        sim.stop()
        thread.join(5)
        sim.close()


def test_the_scan_placed_through_the_recorded_transforms_lies_on_the_walls(recorded_run, tmp_path):
    """Foxglove's way of placing a scan (map -> odom -> base_link at its time) puts its returns
    on the map's walls and cabinets: the channels agree with one another."""
    _, path = recorded_run
    for at in (2.0, 6.0, 9.0):
        scene = mcap_picture.scene_at(path, at)
        scan = scene.latest["/scan"]
        robot = scene.pose("base_link", seconds(scan.timestamp))  # at the scan's own time
        assert robot is not None
        points = mcap_picture.scan_points(scan, robot)
        (entity,) = scene.latest["/world"].entities
        segments = np.vstack(
            [
                np.array([(p.x, p.y) for p in line.points]).reshape(-1, 4)
                if line.type == 2  # a line list: the walls, the doors
                else np.hstack([pts := np.array([(p.x, p.y) for p in line.points]),
                                np.roll(pts, -1, axis=0)])  # a loop: a cabinet
                for line in entity.lines
            ]
        )  # fmt: skip
        distances = point_segment_distance(points, segments).min(axis=1)
        # the laser's noise is 1 cm and the estimate within a few cm; a frame of another tick
        # or a wrong transform puts most returns decimetres off. (The few far returns are the
        # objects that are not on the map.)
        assert np.mean(distances < 0.03) > 0.9, at
    out = tmp_path / "scene.png"
    assert main(["info", str(path), "--picture", str(out), "--at", "6"]) == 0
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > 200


def test_the_viewer_s_views_reach_foxglove_only_while_a_client_takes_them(router, client):
    """``/views/map`` is a CompressedImage of the viewer's world map; until a client subscribes,
    the viewer draws nothing (nobody takes its views)."""
    world = load_world("hospital")
    options = SessionOptions(connect=(router,))
    sim = SimService(options, world=world, clock="realtime")
    viewer = ViewerService(options, world=world)
    threads = [threading.Thread(target=s.serve, daemon=True) for s in (sim, viewer)]
    for thread in threads:
        thread.start()
    live = LiveView(client, KEYS.namespace, "127.0.0.1", 0, world=world)
    try:
        wait_until(lambda: viewer.skipped_draws >= 3, what="the viewer's loop")
        assert viewer.frames == 0
        view, _, image = first_message(live.port, "/views/map")
        assert view["schemaName"] == "foxglove.CompressedImage"
        assert image.format == "jpeg"
        decoded = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
        width, height = viewer.frame.size
        assert decoded.shape == (height, width, 3)
        assert viewer.frames >= 1
    finally:
        live.stop()
        stop_services([sim, viewer], threads)
