"""Control requests and task lists from the network, fuzzed: a request either validates or is
refused with a reason; nothing raises (pure: no Zenoh)."""

import msgpack
from hypothesis import given
from hypothesis import strategies as st

from common.service import read_request
from services.controller.service import ControlRequest as ControllerRequest
from services.mapper.service import ControlRequest as MapperRequest
from services.planner.service import ControlRequest as PlannerRequest
from services.sim.service import ControlRequest as SimRequest
from services.supervisor.service import parse_tasks
from worlds import load_world

MODELS = [SimRequest, MapperRequest, PlannerRequest, ControllerRequest]
HOSPITAL = load_world("hospital")
VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=10,
)  # fmt: skip
REQUESTS = st.dictionaries(
    st.sampled_from(["cmd", "n", "world", "seed", "fine", "seconds", "other"]), VALUES, max_size=4
)


@given(st.sampled_from(MODELS), st.one_of(st.binary(max_size=64), REQUESTS.map(msgpack.packb)))
def test_a_control_request_validates_or_is_refused_with_a_reason(model, payload):
    result = read_request(payload, model)
    assert isinstance(result, model) or (isinstance(result, str) and result)


@given(st.one_of(st.binary(max_size=64), VALUES.map(msgpack.packb)))
def test_a_task_list_is_cabinet_ids_of_the_map_or_a_value_error(payload):
    try:
        ids = parse_tasks(payload, HOSPITAL)
    except ValueError as exc:
        assert str(exc)
    else:
        assert all(i in {c.id for c in HOSPITAL.cabinets} for i in ids)
