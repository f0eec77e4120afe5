import argparse
import subprocess
import sys

import pytest

from pico.cli import count, positive


def test_counts_are_whole_numbers_and_positive_ones_at_least_one():
    assert count("0") == 0 and count("12") == 12 and positive("1") == 1
    for bad, fn, why in [
        ("-1", count, "0 or more"),
        ("x", count, "not a whole number"),
        ("2.5", count, "not a whole number"),
        ("0", positive, "1 or more"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            fn(bad)


def test_a_negative_bench_count_is_refused_naming_the_flag_before_anything_runs():
    result = subprocess.run(
        [sys.executable, "-m", "pico.cli", "bench", "localizer", "--hospitals", "-1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == (
        "pico bench localizer: error: argument --hospitals: must be 0 or more, got -1"
    )
    assert result.stdout == ""
