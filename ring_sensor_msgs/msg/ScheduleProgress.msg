# Progress of the stiffness/damping schedule a simulator node is playing.

# stamp: simulation time of this report; frame_id: empty.
std_msgs/Header header
# Name of the loaded schedule (a preset name, or "custom").
string name
# True while the schedule advances.
bool running
# True if the schedule restarts at its end.
bool repeat
# [s] time since the schedule started, within the current cycle.
float64 elapsed
# [s] duration of one cycle.
float64 duration
# Index of the current segment (0-based) and number of segments.
uint32 segment_index
uint32 segment_count
# Completed cycles (repeat mode).
uint32 cycle
# [N/m], [N s/m] the values the schedule commands now.
float64 stiffness
float64 damping
