"""The topic table and the access control made from it: pure functions, no Zenoh."""

from __future__ import annotations

import copy

import pytest

from common.acl import access_control, acl_problems, includes, permits, probe_keys
from common.lockstep import OUTPUTS
from common.roster import SERVICES
from common.topics import (
    IDENTITIES,
    PUBLISHERS,
    common_name,
    controlled_by,
    puts_of,
    serves_of,
    token_of,
)


@pytest.mark.parametrize(
    ("pattern", "key", "match"),
    [
        ("pico/scan", "pico/scan", True),
        ("pico/*", "pico/scan", True),
        ("pico/*", "pico/event/reached", False),
        ("pico/**", "pico/event/reached", True),
        ("pico/**", "pico", True),  # ** is zero or more chunks
        ("pico/**/state", "pico/sim/state", True),
        ("pico/**/state", "pico/ward/sim/state", True),
        ("pico/**/state", "pico/sim/control", False),
        ("pico/debug/sim/**", "pico/debug/simx/a", False),
        ("pico/a$*", "pico/abc", True),
        ("pico/a$*", "pico/b", False),
        ("pico/scan", "ward/pico/scan", False),
    ],
)
def test_key_expression_inclusion(pattern: str, key: str, match: bool) -> None:
    assert includes(pattern, key) is match


def test_the_table_grants_each_contract_key_to_its_publisher() -> None:
    assert puts_of("sim") == ("scan", "odom", "truth", "event/**", "debug/sim/**")
    assert "cmd_vel" in puts_of("controller") and "cmd_vel" not in puts_of("supervisor")
    assert {"goal", "speak", "open_door"} <= set(puts_of("supervisor"))
    assert puts_of("viewer") == ("debug/viewer/**",)  # it only watches
    assert puts_of("operator") == ("event/**", "supervisor/tasks")
    assert serves_of("supervisor") == ("supervisor/state", "supervisor/tasks")
    assert token_of("operator") is None and token_of("mapper") == "alive/mapper"
    with pytest.raises(ValueError, match="unknown identity 'fleet'"):
        puts_of("fleet")


def test_the_table_agrees_with_the_lockstep_outputs() -> None:
    """Every output the exact lockstep counts is put by its service (one fact, one place)."""
    for service, outputs in OUTPUTS.items():
        for key in outputs:
            assert any(includes(p, key) for p in puts_of(service)), (service, key)
    assert controlled_by() == {
        "mapper": ("supervisor",),
        "planner": ("supervisor",),
        "controller": ("supervisor",),
    }


def test_common_names_carry_the_namespace() -> None:
    assert common_name("ward/pico2", "controller") == "ward/pico2/controller"
    with pytest.raises(ValueError, match="namespace"):
        common_name("bad ns", "sim")


def test_the_access_control_lets_each_identity_put_only_its_keys() -> None:
    acl = access_control(["pico", "ward/pico2"])
    assert acl["default_permission"] == "deny"
    assert len(acl["subjects"]) == 2 * len(IDENTITIES)

    def put(who: str, key: str) -> bool:
        return permits(acl, who, who, "put", "ingress", key)

    assert put("pico/controller", "pico/cmd_vel")
    assert not put("pico/viewer", "pico/cmd_vel")
    assert not put("pico/supervisor", "pico/cmd_vel")
    assert not put("ward/pico2/controller", "pico/cmd_vel")  # another robot's
    assert put("ward/pico2/controller", "ward/pico2/cmd_vel")
    assert put("pico/planner", "pico/event/replan") and not put("pico/viewer", "pico/event/x")
    assert put("pico/operator", "pico/supervisor/tasks")
    assert not put("pico/sim", "pico/lockstep/sim")


def test_a_subject_with_certificate_and_user_needs_both() -> None:
    acl = access_control(["pico"], auth="both")
    assert permits(acl, "pico/controller", "pico/controller", "put", "ingress", "pico/cmd_vel")
    assert not permits(acl, "pico/controller", "pico/viewer", "put", "ingress", "pico/cmd_vel")
    assert not permits(acl, "pico/controller", None, "put", "ingress", "pico/cmd_vel")
    cert_only = access_control(["pico"], auth="cert")
    assert permits(cert_only, "pico/controller", None, "put", "ingress", "pico/cmd_vel")
    users_only = access_control(["pico"], auth="password")
    assert permits(users_only, "anything", "pico/controller", "put", "ingress", "pico/cmd_vel")


def test_everyone_listens_and_reads_states_but_only_commanders_command() -> None:
    acl = access_control(["pico"])
    viewer, operator = "pico/viewer", "pico/operator"
    assert permits(acl, viewer, viewer, "declare_subscriber", "ingress", "pico/scan")
    assert permits(acl, viewer, viewer, "query", "ingress", "pico/sim/state")
    assert not permits(acl, viewer, viewer, "query", "ingress", "pico/sim/control")  # teleport
    assert permits(acl, operator, operator, "query", "ingress", "pico/sim/control")
    sup = "pico/supervisor"
    assert permits(acl, sup, sup, "query", "ingress", "pico/planner/control")
    assert not permits(acl, viewer, viewer, "declare_queryable", "ingress", "pico/sim/control")
    assert permits(acl, viewer, viewer, "put", "egress", "pico/scan")  # delivered to it


def test_the_generated_access_control_has_no_problem() -> None:
    namespaces = ["pico", "ward/pico2", "pico/sub"]
    assert acl_problems(access_control(namespaces), namespaces) == []


def test_a_hand_edited_rule_that_lets_the_viewer_steer_is_named() -> None:
    acl = copy.deepcopy(access_control(["pico"]))
    viewer_puts = next(r for r in acl["rules"] if r["id"] == "pico/viewer:puts")
    viewer_puts["key_exprs"].append("pico/cmd_vel")
    problems = acl_problems(acl, ["pico"], source="router.json")
    assert problems == ["router.json: access control lets pico/viewer put pico/cmd_vel"]


def test_an_allow_all_default_and_a_missing_grant_are_named() -> None:
    acl = copy.deepcopy(access_control(["pico"]))
    acl["rules"] = [r for r in acl["rules"] if r["id"] != "pico/sim:puts"]
    problems = acl_problems(acl, ["pico"])
    assert "router: access control does not let pico/sim put pico/scan" in problems
    acl["default_permission"] = "allow"
    assert any("lets pico/viewer put pico/cmd_vel" in p for p in acl_problems(acl, ["pico"]))


def test_probe_keys_cover_every_key_of_the_table() -> None:
    keys = probe_keys(["pico"])
    for key in PUBLISHERS:
        assert f"pico/{key.replace('**', 'x')}" in keys
    assert all(f"pico/alive/{s}" in keys for s in SERVICES)


def test_namespaces_are_given_once() -> None:
    with pytest.raises(ValueError, match="each once"):
        access_control(["pico", "pico"])
    with pytest.raises(ValueError, match="at least one"):
        access_control([])
