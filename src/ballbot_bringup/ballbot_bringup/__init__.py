"""Launch descriptions, configuration, the ballbot command line, rosbag record/replay and plots."""
