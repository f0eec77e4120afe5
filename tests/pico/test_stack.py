"""pico.stack's own parts: free ports."""

import socket
from typing import Any

import pytest

import pico.stack
from pico.stack import free_port


class ScriptedSocket:
    """A socket whose bind to port 0 gets the next port of ``ports`` (as the OS may offer a
    port it gave before, once nothing listens there)."""

    ports: list[int] = []

    def __enter__(self) -> "ScriptedSocket":
        return self

    def __exit__(self, *exc: Any) -> None:
        pass

    def bind(self, address: tuple[str, int]) -> None:
        assert address == ("127.0.0.1", 0)

    def getsockname(self) -> tuple[str, int]:
        return ("127.0.0.1", self.ports.pop(0))


def test_a_port_is_handed_out_once_even_when_the_os_offers_it_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a session whose router has gone keeps trying its endpoint: a later router on the same
    # port would get its messages
    monkeypatch.setattr(pico.stack, "_HANDED_OUT", set())
    monkeypatch.setattr(pico.stack.socket, "socket", ScriptedSocket)
    ScriptedSocket.ports = [41000, 41000, 41000, 41001, 41000, 41002]
    assert [free_port(), free_port(), free_port()] == [41000, 41001, 41002]
    assert ScriptedSocket.ports == []


def test_a_free_port_can_be_listened_on() -> None:
    port = free_port()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", port))
        sock.listen()
    assert free_port() != port
