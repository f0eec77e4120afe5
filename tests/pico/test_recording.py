"""Record a short run to MCAP and replay it: the same messages come out."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading

import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader

from common.keys import Keys
from common.messages import PoseEstimate, Scan, decode, encode
from common.session import SessionOptions
from pico.cli import main
from pico.foxglove_bridge import from_json, to_json
from pico.stack import alive_services
from services.sim.service import SimService
from tests.conftest import wait_until
from worlds import load_world

KEYS = Keys()


def test_json_form_round_trips_to_the_same_msgpack_bytes():
    value = {"a": [1, 2.5, {"data": b"\x00\xff", "dtype": "<f4", "shape": [0]}], "s": "x"}
    assert from_json(json.loads(json.dumps(to_json(value)))) == value
    pose = PoseEstimate(stamp=0.1, x=1.0, y=2.0, a=0.3, cov=np.eye(3) * 0.01, status="tracking")
    payload = encode(pose)
    back = msgpack.packb(from_json(json.loads(json.dumps(to_json(msgpack.unpackb(payload))))))
    assert back == payload


def test_record_then_replay_gives_the_same_messages(router, client, tmp_path):
    world = load_world("hospital")
    sim = SimService(SessionOptions(connect=(router,)), world=world, clock="realtime", speed=2.0)
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    path = tmp_path / "run.mcap"
    try:
        wait_until(lambda: "sim" in alive_services(client, KEYS), what="the sim")
        assert main(["record", str(path), "--count", "40", "--endpoint", router]) == 0
    finally:
        sim.stop()
        thread.join(5)
        sim.close()
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        recorded = [
            (c.topic, m.data)
            for _, c, m in reader.iter_messages(log_time_order=True)
            if c.topic.startswith("pico/")
        ]
    assert {"pico/scan", "pico/odom", "pico/truth"} <= topics
    assert schemas["pico.Scan"] == "jsonschema" and len(recorded) == 40
    # replay into a listener: every scan comes back and decodes to the recorded one
    got: queue.Queue[bytes] = queue.Queue()
    subscriber = client.declare_subscriber(KEYS.scan, lambda s: got.put(s.payload.to_bytes()))
    assert main(["replay", str(path), "--speed", "4", "--endpoint", router]) == 0
    scans = [json.loads(data) for topic, data in recorded if topic == "pico/scan"]
    for original in scans:
        replayed = decode(got.get(timeout=5), Scan)
        assert replayed.seq == original["seq"] and replayed.stamp == original["stamp"]
        expected = from_json(original["ranges"])
        assert replayed.ranges.tobytes() == expected["data"]
    subscriber.undeclare()


def test_replay_of_a_missing_file_is_one_line(router, capsys):
    assert main(["replay", "/nonexistent/run.mcap", "--endpoint", router]) == 2
    assert "no such recording" in capsys.readouterr().err


def test_info_on_a_file_that_is_not_mcap_is_one_line(tmp_path, capsys):
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording")
    assert main(["info", str(bad)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert str(bad) in line and "not a readable MCAP file" in line
    assert main(["info", str(tmp_path / "none.mcap")]) == 2
    assert "no such recording" in capsys.readouterr().err


def test_record_takes_the_keys_asked_for_minus_the_excluded(router, client, tmp_path):
    sim = SimService(SessionOptions(connect=(router,)), world=load_world("hospital"),
                     clock="realtime", speed=2.0)  # fmt: skip
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    path = tmp_path / "some.mcap"
    try:
        wait_until(lambda: "sim" in alive_services(client, KEYS), what="the sim")
        command = ["record", str(path), "odom", "tru$*", "scan", "--exclude", "scan"]
        assert main([*command, "--count", "20", "--endpoint", router]) == 0
    finally:
        sim.stop()
        thread.join(5)
        sim.close()
    with path.open("rb") as stream:
        topics = {c.topic for c in make_reader(stream).get_summary().channels.values()}
    assert {t for t in topics if t.startswith("pico/")} == {"pico/odom", "pico/truth"}
    # what the Foxglove channels show comes from those keys alone: frames and the map's scene
    assert {t for t in topics if t.startswith("/")} == {"/tf", "/world"}


def test_a_key_that_is_not_a_key_expression_is_one_line(router, capsys, tmp_path):
    assert main(["record", str(tmp_path / "x.mcap"), "tru*", "--endpoint", router]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("pico: KEYS: 'tru*' is not a key expression (")
    assert not (tmp_path / "x.mcap").exists()
    command = ["record", str(tmp_path / "x.mcap"), "--exclude", "a**b", "--endpoint", router]
    assert main(command) == 2
    assert "--exclude: 'a**b'" in capsys.readouterr().err


def test_pico_foxglove_serves_until_it_is_stopped(router, client):
    """The command as a user runs it: its first line names the address; it advertises the
    channels to a client; SIGTERM stops it with everything closed."""
    from websockets.sync.client import connect

    process = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "foxglove", "--port", "0", "--world", "hospital",
         "--endpoint", router],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        assert line.startswith("pico foxglove: ws://127.0.0.1:"), line + process.stderr.read()
        address = line.split()[2]
        with connect(address, subprotocols=["foxglove.sdk.v1"]) as ws:
            topics: set[str] = set()
            while "/scan" not in topics:
                message = json.loads(ws.recv(timeout=5))
                if message["op"] == "advertise":
                    topics |= {c["topic"] for c in message["channels"]}
        assert {"/tf", "/map", "/world", "/views/map"} <= topics
    finally:
        process.terminate()
        code = process.wait(timeout=10)
    assert code == 128 + signal.SIGTERM


def test_bad_files_and_ports_are_one_line(router, capsys, tmp_path):
    assert main(["record", str(tmp_path / "no" / "x.mcap"), "--endpoint", router]) == 2
    assert "no such folder" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("hello")
    assert main(["replay", str(tmp_path / "notes.txt"), "--endpoint", router]) == 2
    assert "not a readable MCAP file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stopped:
        main(["foxglove", "--port", "70000"])
    assert stopped.value.code == 2 and "a port is 0 to 65535" in capsys.readouterr().err
