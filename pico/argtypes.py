"""Argparse types shared by the ``pico`` commands: one message for each kind of bad number."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def number_up_to(limit: float) -> Callable[[str], float]:
    """An argparse type: a number more than 0 and at most ``limit`` (hours, days...)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not 0 < value <= limit:
            raise argparse.ArgumentTypeError(
                f"must be more than 0 and at most {limit:g}, got {text}"
            )
        return value

    return parse
