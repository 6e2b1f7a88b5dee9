"""Repository-wide pytest configuration: the project's ROS test plugin."""

pytest_plugins = ["ballbot_bringup.testing"]
