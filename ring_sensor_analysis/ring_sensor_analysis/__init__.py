"""Recording of ring-sensor topics to rosbag2 (MCAP) and scripts that redraw the thesis's beam and ring figures from bags."""
