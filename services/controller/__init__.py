"""The PICO controller service (not implemented yet)."""
