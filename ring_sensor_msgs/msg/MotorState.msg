# State of the eccentric-mass DC motor, from the simulator or from a rig with an
# encoder/strobe. Why a custom type: no standard message carries speed, voltage and
# current of a DC motor together (sensor_msgs/JointState has no voltage or current).

# stamp: time this state refers to; frame_id: the motor's frame.
std_msgs/Header header
# Counter of this source, +1 per message.
uint64 sequence

# [rad/s] rotor angular velocity (= vibration angular frequency). NaN if not measured.
float64 angular_velocity
# [rad^2/s^2] variance of angular_velocity; 0 = exact (simulator truth), -1 = unknown.
float64 angular_velocity_variance
# [rad] rotor angle, wrapped to [0, 2 pi). NaN if not measured.
float64 angle
# [V] voltage applied to the motor terminals.
float64 voltage
# [A] winding current. NaN if not measured.
float64 current
# [N m] electromagnetic torque minus viscous friction (Eq. 7 of the thesis). NaN if unknown.
float64 torque
