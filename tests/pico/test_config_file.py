"""``pico config dump`` and ``pico config schema``: the defaults written out are a file that the
services accept and that means the same as no file; the schema takes it and refuses what the
services refuse; YAML works as JSON does."""

from __future__ import annotations

import json

import jsonschema
import pytest
import yaml

from common.service import ConfigError, load_config
from pico.cli import main
from pico.config_file import defaults, schema, sections


@pytest.mark.parametrize("form", ["json", "yaml"])
def test_a_dumped_config_loads_to_the_defaults(form, tmp_path, capsys):
    assert main(["config", "dump", *(["--yaml"] if form == "yaml" else [])]) == 0
    text = capsys.readouterr().out
    path = tmp_path / f"stack.{form}"
    path.write_text(text)
    data = yaml.safe_load(text) if form == "yaml" else json.loads(text)
    assert set(data) == {"zenoh", *sections()}
    for name, model in sections().items():
        zenoh_section, loaded = load_config(path, name, model)
        assert zenoh_section == {} and loaded == model()


def test_one_section_and_a_misspelt_one(capsys):
    assert main(["config", "dump", "planner"]) == 0
    assert list(json.loads(capsys.readouterr().out)) == ["planner"]
    assert main(["config", "dump", "planer"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert "no section 'planer'" in line and "did you mean 'planner'" in line


def test_the_schema_takes_the_defaults_and_refuses_what_the_services_refuse(capsys):
    assert main(["config", "schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == schema()
    validator = jsonschema.Draft202012Validator(printed)
    validator.validate(defaults())
    bad = defaults()
    bad["sim"]["drop_scan"] = 0.1  # the services say: unknown key (did you mean drop_scans)
    assert not validator.is_valid(bad)
    bad = defaults()
    bad["simulator"] = {}
    assert not validator.is_valid(bad)
    bad = defaults()
    bad["lockstep"]["planner"] = "two"
    assert not validator.is_valid(bad)


def test_yaml_is_read_like_json_and_a_broken_one_is_named(tmp_path):
    path = tmp_path / "stack.yaml"
    path.write_text("planner:\n  snap_radius: 0.5\nlockstep:\n  planner: 3\n")
    model = sections()["planner"]
    assert load_config(path, "planner", model)[1] == model(snap_radius=0.5)
    assert load_config(path, "lockstep", sections()["lockstep"])[1].planner == 3
    path.write_text("planner:\n  snap_radius: [0.5\n")
    with pytest.raises(ConfigError) as caught:
        load_config(path, "planner", model)
    assert str(caught.value).startswith(f"{path}: not valid YAML at line 3")
    path.write_text("on:\n  snap_radius: 0.5\n")  # YAML reads `on` as True, not a string
    with pytest.raises(ConfigError, match="unknown section 'True'"):
        load_config(path, "planner", model)
    path.write_text("planner:\n  snap_raduis: 0.5\n")
    with pytest.raises(ConfigError) as caught:
        load_config(path, "planner", model)
    assert "snap_raduis" in str(caught.value) and "snap_radius" in str(caught.value)
