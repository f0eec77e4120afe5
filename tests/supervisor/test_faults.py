"""The hospital supervisor's fault clock (services.supervisor.faults), tick by tick."""

from services.supervisor.faults import FaultClock

NEEDED = frozenset({"localizer", "planner", "controller"})


def up(clock, *names):
    for name in names:
        clock.token(name, True)


def test_a_service_never_seen_up_is_not_waited_for():
    clock = FaultClock(NEEDED)
    up(clock, "localizer")
    step = clock.step(1.0)
    assert not step.waiting and not step.began and not step.resend
    assert clock.waiting_for() == []


def test_a_wait_begins_when_a_token_goes_and_ends_with_its_length_and_a_resend():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    assert not clock.step(1.0).waiting
    clock.token("planner", False)
    began = clock.step(2.5)
    assert began.waiting and began.began and began.missing == ("planner",)
    assert not began.resend  # nothing to send to a service that is gone
    again = clock.step(2.6)
    assert again.waiting and not again.began  # one fault, however long
    up(clock, "planner")
    back = clock.step(4.0)
    assert not back.waiting and back.resend
    assert back.waited_s == 4.0 - 2.5
    assert clock.faults == 1 and clock.since is None


def test_gone_and_back_between_two_ticks_resends_without_a_wait():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    clock.step(1.0)
    clock.token("controller", False)
    up(clock, "controller")  # a restart quicker than a tick
    step = clock.step(1.1)
    assert not step.waiting and step.waited_s is None
    assert step.returned == ("controller",) and step.resend
    assert clock.faults == 0
    assert not clock.step(1.2).resend  # once


def test_two_services_gone_are_one_wait_until_both_are_back():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller")
    clock.step(0.0)
    clock.token("planner", False)
    clock.token("localizer", False)
    assert clock.step(1.0).missing == ("localizer", "planner")
    up(clock, "planner")
    half = clock.step(2.0)
    assert half.missing == ("localizer",) and half.waited_s is None and not half.resend
    up(clock, "localizer")
    assert clock.step(3.0).waited_s == 2.0


def test_a_service_the_mission_does_not_need_is_not_waited_for():
    clock = FaultClock(NEEDED)
    up(clock, "localizer", "planner", "controller", "viewer")
    clock.step(0.0)
    clock.token("viewer", False)
    assert not clock.step(1.0).waiting
    up(clock, "viewer")
    assert not clock.step(2.0).resend
