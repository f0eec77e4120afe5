"""``pico secure init`` and ``pico secure check`` on files alone (no Zenoh): fresh secrets
every time, modes, refusals, and each kind of problem the check explains in one line."""

from __future__ import annotations

import datetime
import json
import os
import shutil
import stat
from pathlib import Path

import pytest

from pico.cli import main
from pico.secure import (
    THROWAWAY,
    check_deployment,
    init_deployment,
    read_users,
    run_deployment,
    run_endpoint,
    secret_files,
)

IDENTITY_FILES = ("sim.json", "sim.key", "sim.pem", "viewer.key")


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A deployment to copy and spoil (making one costs a second)."""
    folder = tmp_path_factory.mktemp("made") / "deployment"
    init_deployment(folder, ["pico", "ward/pico2"])
    return folder


@pytest.fixture
def copy(made: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(made, tmp_path / "copy"))


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_init_twice_gives_different_secrets(made: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    init_deployment(again, ["pico", "ward/pico2"])
    names = ("ca.key", "ca.pem", "router.key", "users.txt", *(f"pico/{n}" for n in IDENTITY_FILES))
    for name in names:
        assert (made / name).read_bytes() != (again / name).read_bytes(), name
    first, second = read_users(made / "users.txt"), read_users(again / "users.txt")
    assert first.keys() == second.keys() and len(first) == 16
    assert all(first[user] != second[user] for user in first)
    assert len(set(first.values())) == 16  # and every identity its own


def test_secrets_are_mode_0600_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0)
    try:
        manifest = init_deployment(tmp_path / "d")
    finally:
        os.umask(old)
    folder = tmp_path / "d"
    secrets = secret_files(folder, manifest)
    assert len(secrets) == 3 + 2 * 8 and all(mode(p) == 0o600 for p in secrets)
    assert mode(folder / "ca.pem") == 0o644 and mode(folder / "pico" / "sim.pem") == 0o644


def test_an_existing_folder_is_kept_unless_told(made: Path, tmp_path: Path) -> None:
    before = (made / "ca.key").read_bytes()
    with pytest.raises(ValueError, match="already exists; give --force"):
        init_deployment(made)
    assert (made / "ca.key").read_bytes() == before
    replaced = Path(shutil.copytree(made, tmp_path / "replaced"))
    init_deployment(replaced, force=True)
    assert (replaced / "ca.key").read_bytes() != before
    assert not (replaced / "ward").exists()  # all of the old one is gone
    other = tmp_path / "home"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"not a deployment .* even with --force"):
        init_deployment(other, force=True)
    assert (other / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home", "replaced"]  # no leftovers


def test_a_fresh_deployment_has_no_problem(made: Path) -> None:
    assert check_deployment(made) == []


@pytest.mark.parametrize("auth", ["cert", "password"])
def test_the_other_ways_of_authentication(tmp_path: Path, auth: str) -> None:
    folder = tmp_path / auth
    init_deployment(folder, auth=auth)  # type: ignore[arg-type]
    assert check_deployment(folder) == []
    keys = json.loads((folder / "pico" / "sim.json").read_text())["zenoh"]
    assert ("transport/auth/usrpwd/password" in keys) == (auth == "password")
    assert (folder / "users.txt").exists() == (auth == "password")
    assert (folder / "pico" / "sim.key").exists() == (auth == "cert")


def test_an_expired_certificate(tmp_path: Path) -> None:
    long_ago = datetime.datetime(2020, 1, 1, tzinfo=datetime.UTC)
    init_deployment(tmp_path / "old", now=long_ago, days=30)
    problems = check_deployment(tmp_path / "old")
    assert f"{tmp_path}/old/pico/sim.pem: expired on 2020-01-31 00:00 UTC" in problems
    assert len([p for p in problems if "expired" in p]) == 10  # the CA, router, 8 identities


def test_a_key_readable_by_others(copy: Path) -> None:
    (copy / "pico" / "sim.key").chmod(0o644)
    assert check_deployment(copy) == [
        f"{copy}/pico/sim.key: readable by others (mode 0644); chmod 600 {copy}/pico/sim.key"
    ]


def test_a_mismatched_key_and_a_certificate_of_another_ca(copy: Path, tmp_path: Path) -> None:
    shutil.copy(copy / "pico" / "viewer.key", copy / "pico" / "sim.key")
    init_deployment(tmp_path / "other")
    shutil.copy(tmp_path / "other" / "pico" / "planner.pem", copy / "pico" / "planner.pem")
    shutil.copy(copy / "ward" / "pico2" / "mapper.pem", copy / "pico" / "mapper.pem")
    assert check_deployment(copy) == [
        f"{copy}/pico/sim.pem: does not match its key (another key's certificate)",
        f"{copy}/pico/mapper.pem: does not match its key (another key's certificate)",
        f"{copy}/pico/mapper.pem: common name is 'ward/pico2/mapper', the identity is "
        "'pico/mapper'",
        f"{copy}/pico/planner.pem: not issued by the deployment's CA (PICO deployment CA)",
        f"{copy}/pico/planner.pem: does not match its key (another key's certificate)",
    ]


def test_an_access_control_that_lets_the_viewer_steer(copy: Path) -> None:
    router = json.loads((copy / "router.json").read_text())
    for rule in router["access_control"]["rules"]:
        if rule["id"] == "ward/pico2/viewer:puts":
            rule["key_exprs"].append("ward/pico2/cmd_vel")
    (copy / "router.json").write_text(json.dumps(router))
    assert check_deployment(copy) == [
        f"{copy}/router.json: access control lets ward/pico2/viewer put ward/pico2/cmd_vel"
    ]


def test_a_router_that_takes_no_client_certificates(copy: Path) -> None:
    router = json.loads((copy / "router.json").read_text())
    router["transport/link/tls/enable_mtls"] = False
    router["transport/link/protocols"] = ["tls", "tcp"]
    (copy / "router.json").write_text(json.dumps(router))
    assert len(check_deployment(copy)) == 2


def test_an_identity_file_with_another_password(copy: Path) -> None:
    path = copy / "pico" / "operator.json"
    data = json.loads(path.read_text())
    data["zenoh"]["transport/auth/usrpwd/password"] = "guess"
    path.write_text(json.dumps(data))
    path.chmod(0o600)
    assert check_deployment(copy) == [
        f"{path}: transport/auth/usrpwd/password: not the one in users.txt"
    ]


def test_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "d"
    assert main(["secure", "init", str(folder), "--namespace", "pico", "ward/pico2",
                 "--hosts", "robot.local", "10.0.0.5"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "16 identities in pico, ward/pico2, router for localhost, 127.0.0.1, robot.local" in out
    assert main(["secure", "check", str(folder)]) == 0
    assert capsys.readouterr().out == f"{folder}: ok\n"
    assert main(["secure", "init", str(folder)]) == 2
    assert capsys.readouterr().err == (
        f"pico secure init: {folder}: already exists; give --force to replace it (its secrets go)\n"
    )
    assert main(["secure", "init", str(tmp_path / "e"), "--hosts", "bad_host!"]) == 2
    assert "--hosts: 'bad_host!' is neither an IP address nor a host" in capsys.readouterr().err
    assert main(["secure", "init", str(tmp_path / "e"), "--namespace", "pico", "pico"]) == 2
    assert "--namespace: name each once" in capsys.readouterr().err
    assert main(["secure", "init", str(tmp_path / "e"), "--namespace", "a b"]) == 2
    assert "namespace 'a b' must be words" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()
    (folder / "pico" / "sim.key").chmod(0o640)
    assert main(["secure", "check", str(folder)]) == 1
    captured = capsys.readouterr()
    assert captured.out.splitlines() == [
        f"{folder}/pico/sim.key: readable by others (mode 0640); chmod 600 {folder}/pico/sim.key"
    ]
    assert main(["secure", "check", str(tmp_path / "nothing")]) == 1
    assert "deployment.json: missing" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["secure", "init", str(tmp_path / "e"), "--days", "0"])


def test_pico_run_secure_without_a_folder_makes_one_in_the_run_folder(tmp_path: Path) -> None:
    assert run_endpoint(None, 7000) == "tcp/127.0.0.1:7000"
    assert run_endpoint(THROWAWAY, 7000) == "tls/127.0.0.1:7000"
    made = run_deployment(THROWAWAY, "tls/127.0.0.1:7000", tmp_path)
    assert made == tmp_path / "secure" and check_deployment(made) == []
    assert run_endpoint(made, 7001) == "tls/127.0.0.1:7001"
    assert run_deployment(None, "tcp/127.0.0.1:7000", tmp_path) is None
    with pytest.raises(ValueError, match=r"--endpoint: tcp/127\.0\.0\.1:7000: .* takes tls/"):
        run_deployment(made, "tcp/127.0.0.1:7000", tmp_path)


def test_a_router_certificate_for_other_hosts_and_a_missing_password_list(copy: Path) -> None:
    manifest = json.loads((copy / "deployment.json").read_text())
    manifest["hosts"].append("robot.local")
    (copy / "deployment.json").write_text(json.dumps(manifest))
    (copy / "users.txt").unlink()
    problems = check_deployment(copy)
    assert problems[:2] == [
        f"{copy}/router.pem: not for robot.local",
        f"{copy}/users.txt: missing: the router knows no password",
    ]
    assert len(problems) == 2 + 16  # and each identity's password is not the router's
