# A contiguous block of accelerometer samples from one sensor, uniformly sampled.
#
# Why a custom type: sensor_msgs/Imu carries one sample per message; at 10 kHz that is
# 10,000 messages/s, which rclpy cannot publish or receive reliably. A chunk carries
# N samples with one header, and the sequence/sample index make gaps detectable.

# stamp: time of the FIRST sample in this chunk (sample i is at stamp + i / sample_rate).
# frame_id: the accelerometer's frame (axes as mounted).
std_msgs/Header header

# Chunk counter of this source: +1 for every published chunk. A jump means lost chunks.
uint64 sequence
# Index of the first sample of this chunk since the source started (samples, not chunks).
# Consecutive chunks satisfy next.first_sample_index == first_sample_index + len(x).
uint64 first_sample_index
# [Hz] sampling rate of the samples below.
float64 sample_rate

# [m/s^2] acceleration along the sensor's x, y and z axes; all three have the same length.
# An axis that is not measured holds an empty array.
float32[] x
float32[] y
float32[] z

# Which axis is aligned with the vibration (the one the estimator uses).
uint8 AXIS_X=0
uint8 AXIS_Y=1
uint8 AXIS_Z=2
uint8 vibration_axis

# [m/s^2] full-scale range of the sensor: readings at or beyond +/-range are clipped.
# 0 means unknown / unlimited.
float32 range
# Number of samples in this chunk (any axis) that are at or beyond the range.
uint32 saturated_count
