"""Ballbot controllers: state estimation, balancing, station keeping, velocity, yaw, legs with rest/balance transitions, arms."""
