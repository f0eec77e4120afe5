"""Passages one robot wide, taken one robot at a time: the zones and waiting points by hand,
the replicated table's rule (first come, at most one each, nobody given a second), a property
check over random claims, and a closed loop of two robots meeting at a doorway from opposite
sides, where both pass and never share the zone."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.traffic import (
    Claim,
    TrafficParams,
    TrafficTable,
    decide,
    door_passages,
    next_passage,
    waiting_point,
)

PARAMS = TrafficParams(depth=0.7, margin=0.1, lookahead=2.0, wait_back=0.3)
DOOR = np.array([[0.0, -0.4, 0.0, 0.0], [0.0, 0.0, 0.0, 0.4]])  # two panels across x = 0


def test_a_doors_zone_spans_its_panels_and_its_depth_either_side():
    (passage,) = door_passages([DOOR], PARAMS)
    xs, ys = passage.zone[:, 0], passage.zone[:, 1]
    assert (xs.min(), xs.max()) == pytest.approx((-0.7, 0.7))
    assert (ys.min(), ys.max()) == pytest.approx((-0.5, 0.5))
    assert passage.contains((0.69, 0.49)) and not passage.contains((0.71, 0.0))


def test_the_next_passage_is_the_first_zone_the_path_enters_within_the_lookahead():
    (passage,) = door_passages([DOOR], PARAMS)
    path = np.array([[-3.0, 0.0], [3.0, 0.0]])
    assert next_passage((-3.0, 0.0), path, [passage], 2.0) is None  # 2.3 m away
    found, distance = next_passage((-2.5, 0.0), path, [passage], 2.0)
    assert found is passage and distance == pytest.approx(1.8, abs=0.05)
    assert next_passage((0.2, 0.0), path, [passage], 2.0)[1] == 0.0  # inside


def test_a_robot_waits_before_the_zone_or_backs_out_of_it():
    (passage,) = door_passages([DOOR], PARAMS)
    path = np.array([[-3.0, 0.0], [3.0, 0.0]])
    x, y = waiting_point((-2.5, 0.0), path, passage, 0.3)
    assert (x, y) == pytest.approx((-1.0, 0.0), abs=0.05)
    # inside, 0.2 m east of the line: out to the east side, 0.3 m past the zone's edge
    assert waiting_point((0.2, 0.1), path, passage, 0.3) == pytest.approx((1.0, 0.1))
    assert waiting_point((-0.2, 0.1), path, passage, 0.3) == pytest.approx((-1.0, 0.1))


def test_first_come_then_by_name_and_nobody_holds_two():
    table = TrafficTable()
    table.apply([Claim(3, "b", 0, "acquire"), Claim(3, "a", 0, "acquire")])
    assert table.holders == {0: "a"} and table.asked("b", 0)
    table.apply([Claim(4, "a", 1, "acquire")])  # a holds 0: not given 1 as well
    assert table.holders == {0: "a"}
    table.apply([Claim(5, "c", 1, "acquire")])
    assert table.holders == {0: "a", 1: "c"}  # c holds nothing: 1 is c's, though a asked first
    table.apply([Claim(6, "a", 0, "release")])
    assert table.holders == {0: "b", 1: "c"}  # b was first in 0's queue
    table.apply([Claim(7, "c", 1, "release")])
    assert table.holders == {0: "b", 1: "a"}
    table.apply([Claim(2, "d", 0, "release")])  # a release of what one does not hold: nothing
    assert table.holders == {0: "b", 1: "a"}


claims = st.lists(
    st.tuples(
        st.integers(0, 20), st.sampled_from("abcd"), st.integers(0, 2),
        st.sampled_from(["acquire", "release"]),
    ),
    max_size=40,
)  # fmt: skip


@given(claims)
def test_over_any_claims_a_passage_has_one_holder_and_a_robot_one_passage(batch):
    table = TrafficTable()
    for seq in range(21):
        table.apply([Claim(*c) for c in batch if c[0] == seq])
        held = list(table.holders.values())
        assert len(held) == len(set(held))  # nobody holds two
        for passage, queue in table.waiting.items():  # a free passage has nobody free waiting
            if passage not in table.holders:
                assert all(table.held_by(r) is not None for _, r in queue)


def step_towards(position, target, distance):
    d = np.asarray(target) - position
    n = float(np.linalg.norm(d))
    return np.asarray(target, float) if n <= distance else position + d / n * distance


def test_two_robots_meeting_at_a_door_both_pass_and_never_share_its_zone():
    """a goes east and b west through one door; claims reach the table a tick later (the
    lockstep's d = 1), each robot drives at 0.7 m/s to its goal or its waiting point."""
    (passage,) = door_passages([DOOR], PARAMS)
    goals = {"a": np.array([3.0, 0.1]), "b": np.array([-3.0, -0.1])}
    pos = {"a": np.array([-3.0, 0.1]), "b": np.array([3.0, -0.1])}
    table, pending, inside_together = TrafficTable(), [], 0
    for tick in range(600):
        table.apply(pending)
        pending = []
        for robot in ("a", "b"):
            path = np.array([pos[robot], goals[robot]])
            decision = decide(robot, tuple(pos[robot]), path, [passage], table, PARAMS)
            pending += [Claim(tick, robot, p, op) for p, op in decision.claims]
            target = goals[robot] if decision.wait_at is None else decision.wait_at
            pos[robot] = step_towards(pos[robot], target, 0.7 / 30)
        inside_together += all(passage.contains(tuple(p)) for p in pos.values())
    assert inside_together == 0
    for robot in ("a", "b"):
        assert np.allclose(pos[robot], goals[robot])
    assert table.holders == {}  # both gave it back


def test_a_robot_that_leaves_gives_up_what_it_holds_and_waits_for():
    table = TrafficTable()
    table.apply([Claim(1, "a", 0, "acquire"), Claim(1, "b", 0, "acquire")])
    table.apply([Claim(2, "a", 1, "acquire")])  # a holds 0 and waits for 1
    table.apply([Claim(3, "a", -1, "leave")])
    assert table.holders == {0: "b"} and not table.asked("a", 1)


def test_what_a_robot_claims_after_it_left_does_not_count():
    # a dead robot's last claims come in the batch of its leave, or after it
    table = TrafficTable()
    table.apply([Claim(5, "a", -1, "leave"), Claim(5, "a", 0, "acquire")])
    table.apply([Claim(6, "a", 1, "acquire"), Claim(6, "b", 1, "acquire")])
    assert table.holders == {1: "b"} and not table.asked("a", 0)
