"""The PICO supervisor service (not implemented yet)."""
