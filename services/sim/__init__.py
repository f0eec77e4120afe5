"""The PICO simulator: holonomic base, laser, drifting odometry, doors and walking movers."""
