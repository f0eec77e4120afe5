"""The simulator's tick, the one clock of a run: every stamp is a whole number of ticks.

The simulator steps at this rate, and whoever turns a stamp into a tick or a count of ticks into
seconds (``pico run``'s judge, the benches, the latency model) takes the rate from here rather
than from the simulator's core.
"""

from __future__ import annotations

RATE_HZ = 30.0  # ticks per simulated second (the contract's scan rate)
DT = 1.0 / RATE_HZ  # simulated seconds per tick
