"""Simulated ballbot hardware driver (IMU, inverse mouse-ball drive, yaw drive, legs, arms, laser) and a Nav2-format map server."""
