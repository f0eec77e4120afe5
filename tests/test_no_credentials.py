"""No committed file looks like a credential: a private key, a password or token written out as
a value, or a ``user:password`` line of a router's dictionary file. Every deployment makes its
own (``pico secure init``); none belongs in the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from pico.certificates import key_pem, new_key

ROOT = Path(__file__).resolve().parents[1]
PRIVATE_KEY = re.compile(r"-----BEGIN (?:[A-Z0-9]+ )*PRIVATE KEY-----")
# a secret as a quoted value: "password": "...", password = '...', token: "..."
SECRET_VALUE = re.compile(
    r"""[\w./-]*(?:password|passwd|secret|token)["']?\s*[:=]\s*["']([^"'\s]{8,})["']"""
)
USER_LINE = re.compile(r"^[\w./-]+:[\w\-]{8,}$", re.MULTILINE)  # user:password, alone on a line


def credentials_in(name: str, text: str) -> list[str]:
    """What in ``text`` (of the file ``name``) looks like a credential, one line each."""
    found = [f"{name}: a private key" for _ in PRIVATE_KEY.finditer(text)]
    found += [f"{name}: a secret value {m.group(0)[:40]!r}" for m in SECRET_VALUE.finditer(text)]
    if name.endswith(".txt"):
        found += [f"{name}: a user:password line" for _ in USER_LINE.finditer(text)]
    return found


def committed() -> list[Path]:
    try:
        listing = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git work tree")
    return [ROOT / name for name in listing.decode().split("\0") if name]


def test_no_committed_file_looks_like_a_credential() -> None:
    found: list[str] = []
    files = committed()
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):  # a binary file, or one deleted in the tree
            continue
        found += credentials_in(str(path.relative_to(ROOT)), text)
    assert len(files) > 100 and found == []


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("ca.key", key_pem(new_key()).decode()),
        # (each made up of pieces, so that this file does not look like one itself)
        ("x.pem", "-----BEGIN RSA " + "PRIVATE KEY-----\nMIIB...\n"),
        ("sim.json", '{"transport/auth/usrpwd/password": "' + "sim-demo-90a86e56" + '"}'),
        ("config.yaml", "api_token: '" + "abcdefghijkl'\n"),
        ("users.txt", "sim:" + "sim-demo-90a86e56\nviewer:" + "Zq3xYbT0pLk9\n"),
    ],
)
def test_the_scan_finds_what_deploy_secure_used_to_hold(name: str, text: str) -> None:
    assert credentials_in(name, text)


def test_the_scan_passes_code_that_handles_passwords() -> None:
    code = 'keys["transport/auth/usrpwd/password"] = password\nPASSWORD = "transport/x"\n'
    assert credentials_in("secure.py", code) == []
    assert credentials_in("notes.txt", "see: https://example.org\n") == []
