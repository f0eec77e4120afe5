"""The progress prefix of the bench rows, on a clock the test sets."""

from __future__ import annotations

from pico.progress import Progress, clock_text


def test_clock_text():
    assert [clock_text(s) for s in (0, 59.4, 61, 3600, 3725)] == [
        "0:00", "0:59", "1:01", "1:00:00", "1:02:05",
    ]  # fmt: skip


def test_the_eta_is_the_mean_pace_so_far_times_the_rows_left():
    now = [100.0]
    progress = Progress(20, clock=lambda: now[0])
    now[0] = 130.0  # 2 rows in 30 s: 15 s a row, 18 rows left
    line = progress.prefix(2)
    assert line.startswith("[ 2/20]  0:30 ETA  4:30")
    assert len(line) == len(progress.blank) == len(progress.prefix(20))
    now[0] = 400.0
    assert progress.prefix(20).startswith("[20/20]  5:00 ETA  0:00")
