"""StyleG1 bring-up: the topic table, launch-less process graphs, trial recording to rosbag2, bag reading."""
