"""The table of data keys (common.keys.TOPICS) and the key helpers."""

import pytest

from common import messages
from common.keys import DATA_KEYS, TOPICS, Keys, topic_of
from common.roster import OPERATOR, SERVICES
from common.topics import PUBLISHERS


def test_a_key_is_found_with_its_model_and_an_event_kind_by_its_family():
    assert topic_of("scan").model is messages.Scan
    assert topic_of("cmd_vel").model is messages.Twist
    assert topic_of("event/reached").key == "event/**"
    assert topic_of("event/reached").model is messages.Event
    # not data keys: debug data, states, a key that only starts like one
    assert topic_of("debug/controller/fields") is None
    assert topic_of("sim/state") is None
    assert topic_of("scans") is None
    assert topic_of("event") is None


def test_each_data_key_is_once_in_the_table_and_put_by_known_identities():
    assert len(set(DATA_KEYS)) == len(DATA_KEYS) == len(TOPICS)
    for topic in TOPICS:
        assert issubclass(topic.model, messages.Message)
        assert set(topic.publishers) <= {*SERVICES, OPERATOR}, topic.key
        assert PUBLISHERS[topic.key] == topic.publishers  # the access control takes it from here


def test_the_viewer_puts_no_data_key():
    assert all("viewer" not in topic.publishers for topic in TOPICS)


@pytest.mark.parametrize("namespace", ["pico", "ward3/pico2"])
def test_a_relative_key_goes_under_the_namespace(namespace):
    keys = Keys(namespace)
    assert keys.of("scan") == keys.scan == f"{namespace}/scan"
    assert keys.relative(keys.of("event/reached")) == "event/reached"
