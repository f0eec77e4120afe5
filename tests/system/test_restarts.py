"""``Stack.revive``, which ``pico run`` calls each loop: a service that exits is started again
after a back-off that doubles (0.5, 1, 2 s), at most ``MAX_RESTARTS`` times, with its old logs
kept; the router is started again on its endpoint and the services are found through it."""

from __future__ import annotations

import contextlib
import time

from common.keys import Keys
from pico.stack import MAX_RESTARTS, RESTART_BACKOFF_S, Stack, alive_services, free_port


def test_a_service_is_started_again_after_a_doubling_back_off_at_most_three_times(tmp_path):
    with Stack(f"tcp/127.0.0.1:{free_port()}", log_dir=tmp_path) as stack:
        stack.start_router()
        stack.start_service("planner")
        waits = []
        for _ in range(MAX_RESTARTS):
            stack.kill("planner")
            started = time.monotonic()
            assert stack.revive() == (["planner"], None)
            waits.append(time.monotonic() - started)
        stack.kill("planner")
        restarted, failure = stack.revive()
        assert restarted == [] and failure is not None and failure.startswith("planner exited")
        assert stack.restarts == {"planner": MAX_RESTARTS}
    # each wait is the back-off plus the start: 0.5, 1 and 2 s at least, and the start (the
    # same each time, to within a second on a busy machine) cannot hide the doubling
    for k, wait in enumerate(waits):
        assert wait >= RESTART_BACKOFF_S * 2**k, waits
    assert waits[2] - waits[0] > (4 - 1) * RESTART_BACKOFF_S - 1.0, waits  # 1.5 s, less 1 s
    logs = sorted(path.name for path in tmp_path.glob("planner*.log"))
    assert logs == ["planner.1.log", "planner.2.log", "planner.3.log", "planner.log"]


def test_the_router_is_started_again_on_its_endpoint_and_finds_the_services(tmp_path):
    with Stack(f"tcp/127.0.0.1:{free_port()}", log_dir=tmp_path) as stack:
        stack.start_router()
        stack.start_service("planner")
        stack.kill("router")
        assert stack.dead() == ["router"]
        assert stack.revive() == (["router"], None)
        deadline = time.monotonic() + 20
        with contextlib.closing(stack.session()) as session:  # a client of the new router
            while "planner" not in alive_services(session, Keys()):
                assert time.monotonic() < deadline, "the planner never reached the new router"
                time.sleep(0.1)
        assert stack.dead() == [] and stack.restarts == {"router": 1}
        assert stack.revive(fixed=("router",)) == ([], None)  # nothing down: nothing to do
