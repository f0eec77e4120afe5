"""The shipped profiles (``deploy/profiles``) and the ablation's rows: every profile is a config
file the services accept, ``default`` is today's behaviour key for key, ``seed`` sets every
option that ``default`` sets, and each ablation row differs from its base in its own keys only."""

from __future__ import annotations

import json

import pytest

from common.service import load_config
from pico.ablation import IMPROVEMENTS, rows
from pico.config_file import sections
from pico.profiles import (
    ProfileError,
    get_key,
    merge,
    profile_names,
    profile_path,
    read_profile,
    stack_config,
    with_key,
)


def leaves(data, prefix=""):
    """Every ``section.key`` of a config mapping that holds a value, comments left out."""
    out = {}
    for key, value in data.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            out.update(leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_the_shipped_profiles_are_config_files_the_services_accept():
    assert {"default", "seed"} <= set(profile_names())
    for name in profile_names():
        for section, model in sections().items():
            load_config(profile_path(name), section, model)  # raises on a bad key or value


def test_the_default_profile_is_the_services_defaults_key_for_key():
    dumped = {name: model().model_dump(mode="json") for name, model in sections().items()}
    for key, value in leaves(read_profile("default")).items():
        assert get_key(dumped, key) == value, key


def test_the_seed_profile_gives_a_value_to_every_option_and_differs_in_each():
    seed, default = leaves(read_profile("seed")), leaves(read_profile("default"))
    assert set(seed) == set(default)
    assert all(seed[k] != default[k] for k in seed)
    ablated = {key for imp in IMPROVEMENTS for key in imp.keys}
    assert ablated == set(seed)  # every departure has its row in the ablation, and no more


def test_each_ablation_row_differs_from_its_base_in_its_improvements_keys_only():
    seed, default = read_profile("seed"), read_profile("default")
    table = rows(seed, default)
    by_label = {r.label: r for r in table}
    for imp in IMPROVEMENTS:
        (on,) = [r for r in table if r.label.startswith(f"seed + {imp.name} ")]
        off = by_label[f"default - {imp.name}"]
        changed_on = {k for k, v in leaves(on.config).items() if leaves(seed)[k] != v}
        changed_off = {k for k, v in leaves(off.config).items() if leaves(default)[k] != v}
        assert changed_on == changed_off == set(imp.keys)
        assert on.missions == off.missions == imp.missions
    assert len(table) == 2 + 2 * len(IMPROVEMENTS)


def test_only_the_asked_missions_are_run():
    table = rows(read_profile("seed"), read_profile("default"), missions=("escape",))
    assert all(r.missions == ("escape",) for r in table)
    escape_only = [i for i in IMPROVEMENTS if "escape" in i.missions]
    assert len(table) == 2 + 2 * len(escape_only)


def test_a_config_file_wins_over_the_profile_key_by_key(tmp_path):
    own = tmp_path / "mine.json"
    own.write_text(json.dumps({"controller": {"field": {"influence": 0.7}}}))
    merged = json.loads(stack_config("seed", own, tmp_path).read_text())
    assert merged["controller"]["field"]["influence"] == 0.7
    assert merged["controller"]["field"]["repulsion"] == "seed_sum"  # the profile's, kept
    assert merged["planner"] == read_profile("seed")["planner"]
    assert stack_config("seed", None, tmp_path) == profile_path("seed")
    assert stack_config(None, own, tmp_path) == own


def test_an_unknown_profile_names_the_ones_there_are():
    with pytest.raises(ProfileError, match=r"no profile 'sed'.*did you mean 'seed'.*default"):
        profile_path("sed")


def test_keys_by_dotted_name():
    data = {"a": {"b": {"c": 1}}, "d": 2}
    assert get_key(data, "a.b.c") == 1
    assert with_key(data, "a.b.e", 3) == {"a": {"b": {"c": 1, "e": 3}}, "d": 2}
    assert data == {"a": {"b": {"c": 1}}, "d": 2}  # not changed in place
    assert merge(data, {"a": {"b": {"c": 5}}}) == {"a": {"b": {"c": 5}}, "d": 2}
    with pytest.raises(KeyError):
        get_key(data, "a.x")


def test_a_run_names_its_profile_or_its_config_file(tmp_path):
    from pathlib import Path

    from pico.profiles import profile_label

    assert profile_label("seed", None) == "seed"
    assert profile_label(None, None) == "default"
    assert profile_label(None, Path("/x/mine.json")) == "config mine.json"


def test_either_half_of_the_ablation_alone():
    seed, default = read_profile("seed"), read_profile("default")
    whole = rows(seed, default)
    halves = rows(seed, default, sides=("seed",)) + rows(seed, default, sides=("default",))
    assert [r.label for r in halves] == [r.label for r in whole]
    assert {r.label.split()[0] for r in rows(seed, default, sides=("default",))} == {"default"}


def test_without_the_bases_only_the_improvements_rows_are_left():
    seed, default = read_profile("seed"), read_profile("default")
    whole = rows(seed, default)
    bare = rows(seed, default, bases=False)
    assert [r.label for r in bare] == [r.label for r in whole if r.label not in ("seed", "default")]
    assert len(bare) == len(whole) - 2
