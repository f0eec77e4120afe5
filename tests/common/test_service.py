"""The service shell, with a real in-process router: state, liveliness, rejections, shutdown."""

from __future__ import annotations

import logging
import threading
import time

import msgpack
import numpy as np
import pytest

from common.keys import Keys
from common.messages import Odometry, Scan, Twist, encode, unpack_map
from common.service import EmptyConfig, Latest, RateLimitedLog, RecentTicks, Service
from common.session import SessionOptions
from pico.stack import alive_services
from tests.conftest import wait_until


class Echo(Service[EmptyConfig]):
    name = "echo"
    Config = EmptyConfig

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


KEYS_CMD_VEL = Keys().cmd_vel


class Reading(Service[EmptyConfig]):
    """Reads its Twists from a FIFO."""

    name = "reading"
    Config = EmptyConfig

    def __init__(self, options: SessionOptions) -> None:
        super().__init__(options)
        self.twists = self.reader(self.keys.cmd_vel, Twist)


def test_a_reader_keeps_the_newest_and_counts_what_it_drops_when_read(router, client):
    service = Reading(SessionOptions(connect=(router,)))
    cmd = client.declare_publisher(KEYS_CMD_VEL)
    try:
        wait_until(lambda: cmd.matching_status.matching, what="the reader's subscription")
        for seq in (1, 2, 3):
            cmd.put(encode(Twist(stamp=seq / 30, seq=seq, vx=0.0, vy=0.0, va=0.0)))
        cmd.put(b"\x93\x01")  # not a map
        cmd.put(msgpack.packb({"seq": 4}))  # fields missing
        cmd.put(msgpack.packb({"end": True}))  # sent last: once it is counted, all is read

        def rejected() -> int:
            service.drain_readers()
            return service.rejected.get(KEYS_CMD_VEL, 0)

        wait_until(lambda: rejected() == 3, what="three rejections")
        assert service.twists.get().seq == 3 and service.twists.count == 3
        assert service.twists.take(3) == (3, None)  # nothing new since count 3
        cmd.put(encode(Twist(stamp=0.2, seq=6, vx=0.0, vy=0.0, va=0.0)))
        wait_until(lambda: service.twists.count == 4, what="one more Twist")
        assert service.twists.take(3)[1].seq == 6
    finally:
        cmd.undeclare()
        service.close()


def test_debug_data_is_wanted_only_while_someone_listens(router, client):
    service = Reading(SessionOptions(connect=(router,)))
    heard = []
    try:
        assert not service.debug_wanted("probe")
        service.publish_debug("probe", {"n": 1})  # nobody listens: not sent
        subscriber = client.declare_subscriber(
            "pico/debug/reading/probe",
            lambda sample: heard.append(unpack_map(sample.payload.to_bytes())),
        )
        wait_until(lambda: service.debug_wanted("probe"), what="the subscriber to be known")
        service.publish_debug("probe", {"n": 2})
        wait_until(lambda: heard, what="the debug message")
        subscriber.undeclare()
        wait_until(lambda: not service.debug_wanted("probe"), what="the subscriber to be gone")
        assert heard == [{"n": 2}]
    finally:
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


def _odom(seq: int, x: float | None = None) -> Odometry:
    return Odometry(seq=seq, stamp=seq / 30, x=float(seq) if x is None else x, y=0.0, a=0.0)


def _scan(seq: int, odom_seq: int | None = None) -> Scan:
    return Scan(
        odom_seq=odom_seq,
        stamp=seq / 30,
        seq=seq,
        angle_min=0.0,
        angle_max=0.2,
        angle_increment=0.1,
        range_min=0.1,
        range_max=10.0,
        ranges=np.ones(3, np.float32),
    )


def test_recent_ticks_pair_by_tick_and_by_stamp_and_forget_on_a_reset():
    ticks = RecentTicks(keep_odometry=3)
    for seq in range(5):
        ticks.put_odometry(_odom(seq))
    ticks.put_scan(_scan(4))
    scan, odom = ticks.next_scan(timeout=0.0, odometry_wait=0.0)
    assert scan.seq == 4 and odom.x == 4.0
    assert ticks.next_scan(timeout=0.0, odometry_wait=0.0) is None  # handed out already
    assert ticks.at_stamp(3 / 30).x == 3.0
    assert ticks.at_stamp(1 / 30) is None  # forgotten: only three are kept
    ticks.put_odometry(_odom(0, x=9.0))  # the simulator was reset
    ticks.put_scan(_scan(0))
    assert ticks.at_stamp(3 / 30) is None
    scan, odom = ticks.next_pair(timeout=0.0)
    assert scan.seq == 0 and odom.x == 9.0


def test_late_odometry_is_waited_for_once_then_the_newest_reading_is_taken():
    ticks = RecentTicks()
    for seq in range(3):
        ticks.put_odometry(_odom(seq))
    ticks.put_scan(_scan(4))
    started = time.monotonic()
    _, odom = ticks.next_scan(timeout=0.0, odometry_wait=0.2)
    assert odom.x == 2.0 and ticks.late  # waited, then the newest
    assert time.monotonic() - started >= 0.2
    ticks.put_scan(_scan(5))
    started = time.monotonic()
    _, odom = ticks.next_scan(timeout=0.0, odometry_wait=5.0)
    assert odom.x == 2.0  # late already: no wait
    assert time.monotonic() - started < 1.0
    ticks.put_odometry(_odom(6))
    ticks.put_scan(_scan(6))
    _, odom = ticks.next_scan(timeout=0.0, odometry_wait=5.0)
    assert odom.x == 6.0 and not ticks.late  # on time again


def test_exact_pairs_wait_for_the_scans_own_reading_and_skip_older_scans():
    ticks = RecentTicks()
    for seq in range(4):
        ticks.put_scan(_scan(seq))
    ticks.put_odometry(_odom(0))
    ticks.put_odometry(_odom(1))
    scan, odom = ticks.next_pair(timeout=0.0)  # scans 2 and 3 have no reading yet
    assert scan.seq == odom.seq == 1
    assert ticks.next_pair(timeout=0.0) is None
    ticks.put_odometry(_odom(2))
    ticks.put_odometry(_odom(3))
    scan, odom = ticks.next_pair(timeout=0.0)  # scan 2 is skipped: 3 is newer
    assert scan.seq == odom.seq == 3


def test_lockstep_hands_out_every_scan_in_order_with_its_reading_however_late_it_comes():
    ticks = RecentTicks()
    for seq in (0, 1, 2):
        ticks.put_scan(_scan(seq))
    ticks.put_odometry(_odom(0))
    of_tick, (scan, odom) = ticks.next_in_order(timeout=0.0, exact=False, odometry_wait=0.0)
    assert of_tick is scan and scan.seq == odom.seq == 0
    late = threading.Timer(0.2, ticks.put_odometry, [_odom(1)])
    late.start()
    of_tick, (scan, odom) = ticks.next_in_order(timeout=0.0, exact=False, odometry_wait=5.0)
    late.join()
    assert (
        of_tick.seq == 1 and odom is not None and odom.seq == 1
    )  # waited: not the newest, nor none
    of_tick, (scan, odom) = ticks.next_in_order(timeout=0.0, exact=False, odometry_wait=None)
    assert of_tick.seq == 2 and odom is None  # a service without odometry does not wait for it
    assert ticks.next_in_order(timeout=0.0, exact=False, odometry_wait=None) is None


def test_lockstep_exact_pairs_follow_the_reading_that_went_out_with_the_scan():
    ticks = RecentTicks()
    for seq in range(4):  # odometry two ticks late: scan k went out with reading k - 2
        ticks.put_scan(_scan(seq, odom_seq=seq - 2 if seq >= 2 else -1))
    ticks.put_odometry(_odom(0))
    ticks.put_odometry(_odom(1))
    pairs = [ticks.next_in_order(timeout=0.0, exact=True, odometry_wait=0.0) for _ in range(4)]
    assert [of_tick.seq for of_tick, _ in pairs] == [0, 1, 2, 3]
    assert [None if p is None else (p[0].seq, p[1].seq) for _, p in pairs] == [
        None, None, (0, 0), (1, 1),
    ]  # fmt: skip
