"""The PICO supervisor: the mission's state machine, which sets the controller's goals."""
