"""The service shell, with a real in-process router: state, liveliness, rejections, shutdown."""

from __future__ import annotations

import logging
import threading
import time

import msgpack
import pytest

from common.keys import Keys
from common.messages import Odometry, Twist, encode, unpack_map
from common.service import Latest, RateLimitedLog, RecentOdometry, Service
from common.session import SessionOptions
from pico.stack import alive_services
from tests.conftest import wait_until


class Echo(Service):
    name = "echo"

    def __init__(self, options: SessionOptions) -> None:
        super().__init__(options)
        self.twists = self.subscribe(self.keys.cmd_vel, Twist)

    def state(self):
        latest = self.twists.get()
        return {**super().state(), "last_seq": None if latest is None else latest.seq}


def test_state_liveliness_and_rejections_over_zenoh(router, client):
    keys = Keys("ward3/pico2")
    service = Echo(SessionOptions(namespace="ward3/pico2", connect=(router,)))
    thread = threading.Thread(target=service.serve)
    thread.start()
    try:
        wait_until(lambda: "echo" in alive_services(client, keys), what="the liveliness token")
        client.put(keys.cmd_vel, b"\x93\x01")
        client.put(keys.cmd_vel, msgpack.packb({"seq": 1}))
        client.put(keys.cmd_vel, encode(Twist(stamp=0.5, seq=15, vx=0.0, vy=0.0, va=0.0)))
        client.put("pico/cmd_vel", encode(Twist(stamp=0.5, seq=99, vx=0.0, vy=0.0, va=0.0)))
        wait_until(lambda: service.twists.count == 1, what="the valid Twist")
        (reply,) = client.get(keys.state("echo"), timeout=5.0)
        state = unpack_map(reply.ok.payload.to_bytes())
        assert state["rejected"] == {"ward3/pico2/cmd_vel": 2}
        assert state["last_seq"] == 15  # the other namespace's message never arrived
    finally:
        service.stop()
        thread.join(5)
        service.close()
    assert not thread.is_alive()
    wait_until(lambda: "echo" not in alive_services(client, keys), what="the token to go")


class Other(Echo):
    name = "other"


def test_a_wildcard_state_query_gets_one_reply_per_service(router, client):
    keys = Keys()
    services = [cls(SessionOptions(connect=(router,))) for cls in (Echo, Other)]
    threads = [threading.Thread(target=s.serve) for s in services]
    for thread in threads:
        thread.start()
    try:
        wait_until(lambda: {"echo", "other"} <= alive_services(client, keys), what="the tokens")
        replies = list(client.get(keys.all_states, timeout=5.0))  # default consolidation
        assert sorted(str(r.ok.key_expr) for r in replies) == [
            "pico/echo/state",
            "pico/other/state",
        ]
        assert sorted(unpack_map(r.ok.payload.to_bytes())["service"] for r in replies) == [
            "echo",
            "other",
        ]
    finally:
        for service, thread in zip(services, threads, strict=True):
            service.stop()
            thread.join(5)
            service.close()


def test_latest_keeps_the_newest_and_waits_for_an_accepted_value():
    holder: Latest[int] = Latest()  # type: ignore[type-var]
    assert holder.take(0) == (0, None)
    holder.put(1)
    holder.put(2)
    assert holder.take(0) == (2, 2)
    assert holder.take(2) == (2, None)
    assert holder.wait_for(lambda v: v >= 5, timeout=0.05) is None
    threading.Timer(0.05, holder.put, args=(7,)).start()
    assert holder.wait_for(lambda v: v >= 5, timeout=5.0) == 7


def test_rate_limited_log_says_each_kind_once_per_interval(caplog):
    log = RateLimitedLog(logging.getLogger("pico.test"), interval=60.0)
    with caplog.at_level(logging.WARNING, logger="pico.test"):
        for _ in range(5):
            log.warning("a", "first kind")
        log.warning("b", "second kind")
    assert [r.getMessage() for r in caplog.records] == ["first kind", "second kind"]
    log.interval = 0.0
    with caplog.at_level(logging.WARNING, logger="pico.test"):
        log.warning("a", "first kind again")
    assert caplog.records[-1].getMessage() == "first kind again (+4 more like it)"


def test_keys_follow_the_namespace_and_refuse_wildcards():
    keys = Keys("ward3/pico2")
    assert (keys.scan, keys.state("sim"), keys.alive("sim")) == (
        "ward3/pico2/scan",
        "ward3/pico2/sim/state",
        "ward3/pico2/alive/sim",
    )
    assert Keys().event("collision") == "pico/event/collision"
    for bad in ("", "pico/*", "a//b", "/pico", "pico/"):
        with pytest.raises(ValueError, match="namespace"):
            Keys(bad)


def test_recent_odometry_pairs_by_tick_and_by_stamp_and_forgets_on_a_reset():
    recent = RecentOdometry(keep=3)
    for seq in range(5):
        recent.put(Odometry(seq=seq, stamp=seq / 30, x=float(seq), y=0.0, a=0.0))
    assert recent.for_tick(4, timeout=0.0).x == 4.0
    assert recent.for_tick(1, timeout=0.0).x == 4.0  # gone: the newest instead
    assert recent.at_stamp(3 / 30).x == 3.0
    assert recent.at_stamp(1 / 30) is None
    recent.put(Odometry(seq=0, stamp=0.0, x=9.0, y=0.0, a=0.0))  # the simulator was reset
    assert recent.at_stamp(3 / 30) is None and recent.for_tick(0, timeout=0.0).x == 9.0


def test_late_odometry_is_waited_for_once_then_the_newest_reading_is_taken():
    recent = RecentOdometry()
    for seq in range(3):
        recent.put(Odometry(seq=seq, stamp=seq / 30, x=float(seq), y=0.0, a=0.0))
    started = time.monotonic()
    assert recent.for_tick(4, timeout=0.2).x == 2.0 and recent.late  # waited, then the newest
    assert time.monotonic() - started >= 0.2
    started = time.monotonic()
    assert recent.for_tick(5, timeout=5.0).x == 2.0  # late already: no wait
    assert time.monotonic() - started < 1.0
    recent.put(Odometry(seq=6, stamp=6 / 30, x=6.0, y=0.0, a=0.0))
    assert recent.for_tick(6, timeout=5.0).x == 6.0 and not recent.late  # on time again
