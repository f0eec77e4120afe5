"""The PICO controller: turns the goal and each scan into a velocity command."""
