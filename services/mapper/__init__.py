"""The PICO mapper service (not implemented yet)."""
