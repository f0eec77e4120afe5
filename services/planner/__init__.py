"""The PICO planner service (not implemented yet)."""
