"""Stack config files: ``common.service.load_config`` and the strict models behind it."""

import json

import pytest
from pydantic import Field

from common.config import StrictModel, did_you_mean
from common.service import ConfigError, load_config


class Limits(StrictModel):
    max_speed: float = 0.5


class DemoConfig(StrictModel):
    """A small service section for the tests."""

    rate_hz: float = Field(10.0, gt=0)
    label: str = "demo"
    limits: Limits = Limits()


def write(tmp_path, content):
    path = tmp_path / "stack.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def refused(path, *fragments, service="planner"):
    with pytest.raises(ConfigError) as info:
        load_config(path, service, DemoConfig)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


def test_valid_file_returns_zenoh_section_and_model(tmp_path):
    zenoh = {"mode": "client", "connect": {"endpoints": ["tcp/127.0.0.1:7447"]}}
    path = write(
        tmp_path,
        {
            "zenoh": zenoh,
            "planner": {"rate_hz": 5.0, "limits": {"max_speed": 0.3}, "_comment": "ignored"},
            "sim": {"anything": "other sections are not this service's business"},
        },
    )
    zenoh_section, config = load_config(path, "planner", DemoConfig)
    assert zenoh_section == zenoh
    assert isinstance(config, DemoConfig)
    assert config.rate_hz == 5.0
    assert config.limits.max_speed == 0.3
    assert config.label == "demo"  # default kept


def test_absent_section_and_no_file_give_defaults(tmp_path):
    zenoh_section, config = load_config(write(tmp_path, {}), "planner", DemoConfig)
    assert zenoh_section == {}
    assert config == DemoConfig()
    assert load_config(None, "planner", DemoConfig) == ({}, DemoConfig())


def test_unknown_section(tmp_path):
    refused(write(tmp_path, {"simm": {}}), "unknown section 'simm'", "did you mean 'sim'")


def test_unknown_section_without_a_close_match(tmp_path):
    message = refused(write(tmp_path, {"zzzzzz": {}}), "unknown section 'zzzzzz'")
    assert "did you mean" not in message


def test_unknown_key_in_section(tmp_path):
    path = write(tmp_path, {"planner": {"rate_hx": 5.0}})
    refused(path, "planner", "unknown key 'rate_hx'", "did you mean 'rate_hz'")


def test_unknown_key_in_nested_section(tmp_path):
    path = write(tmp_path, {"planner": {"limits": {"max_sped": 1.0}}})
    refused(path, "planner.limits", "unknown key 'max_sped'", "did you mean 'max_speed'")


def test_bad_value_names_section_and_key(tmp_path):
    refused(write(tmp_path, {"planner": {"rate_hz": "fast"}}), "planner.rate_hz")
    refused(write(tmp_path, {"planner": {"rate_hz": -1.0}}), "planner.rate_hz", "greater than")


def test_section_of_another_service_is_not_checked_against_this_model(tmp_path):
    path = write(tmp_path, {"sim": {"rate_hx": 1}})
    assert load_config(path, "planner", DemoConfig)[1] == DemoConfig()
    refused(path, "sim", "unknown key 'rate_hx'", service="sim")


def test_missing_file(tmp_path):
    refused(tmp_path / "absent.json", "cannot read")


def test_bad_json(tmp_path):
    # line 3 is `  "sim": }`: the brace is the 10th character
    path = write(tmp_path, '{\n  "zenoh": {},\n  "sim": }\n')
    refused(path, "not valid JSON", "line 3 column 10")


def test_not_an_object(tmp_path):
    refused(write(tmp_path, "[]"), "JSON object")


def test_zenoh_section_must_be_an_object(tmp_path):
    refused(write(tmp_path, {"zenoh": "client"}), "zenoh")


def test_did_you_mean():
    assert did_you_mean("wals", ["walls", "points"]) == " (did you mean 'walls'?)"
    assert did_you_mean("xyz", ["walls", "points"]) == ""
