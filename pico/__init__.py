"""The ``pico`` command: run demos and benchmarks, check and generate worlds, inspect a robot."""
