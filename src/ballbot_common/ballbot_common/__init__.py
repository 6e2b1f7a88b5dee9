"""Shared rclpy plumbing of the ballbot nodes (see the modules)."""
