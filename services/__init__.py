"""The PICO services, each runnable as ``python -m services.<name>``."""
