"""Shared parts of the PICO stack: messages, codec, keys, sessions, the service shell, worlds."""
