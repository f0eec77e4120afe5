"""The latency in ticks that ``pico bench latency`` declares for a handling time."""

from pico.latency_bench import latency_ticks


def test_a_latency_is_the_ticks_a_p99_handling_time_fits_in():
    assert latency_ticks(0.5) == 1  # well within a tick: used from the next one
    assert latency_ticks(33.3) == 1
    assert latency_ticks(33.4) == 2  # just over one tick of 1/30 s
    assert latency_ticks(70.0) == 3
