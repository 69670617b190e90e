"""Recording runs as rosbag2 MCAP bags, recovery, replay, reports, and the Foxglove bridge."""
