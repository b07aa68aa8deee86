# Online estimate of the load the ring (or beam) motor shakes, from the accelerometer.
# Why a custom type: stiffness, normalized force level and the branch/validity of an
# inversion have no standard message. Grip force is also published as
# geometry_msgs/WrenchStamped for stacks that only want a force.

# stamp: time of the LAST sample of the analysis window this estimate describes.
# frame_id: the accelerometer frame of the source.
std_msgs/Header header
# Counter of this estimator, +1 per message.
uint64 sequence
# [s] length of the analysis window.
float64 window_duration

# [rad/s] motor angular velocity (vibration angular frequency) and its variance [rad^2/s^2].
float64 motor_frequency
float64 motor_frequency_variance
# [m/s^2] amplitude of the vibration acceleration at the motor frequency, and variance [m^2/s^4].
float64 vibration_amplitude
float64 vibration_amplitude_variance

# [N/m] total stiffness and variance [N^2/m^2].
float64 stiffness
float64 stiffness_variance
# [N/m] muscle stiffness (total minus skin, by the thesis's Figure 5 mapping) and variance.
float64 muscle_stiffness
float64 muscle_stiffness_variance
# [N s/m] damping implied by the estimate and its variance; NaN if not estimated.
float64 damping
float64 damping_variance
# [1] normalized force level as a fraction (0 = none, 1 = maximum) and its variance.
float64 normalized_force_level
float64 normalized_force_level_variance
# [N] grip force and variance [N^2].
float64 grip_force
float64 grip_force_variance

# Which side of the resonance the inversion chose. Speed is not monotone in stiffness:
# on the SUBCRITICAL branch the motor turns slower than the natural frequency (stiff side,
# speed rises with stiffness); on the SUPERCRITICAL branch faster (soft side).
uint8 BRANCH_UNKNOWN=0
uint8 BRANCH_SUBCRITICAL=1
uint8 BRANCH_SUPERCRITICAL=2
uint8 branch

# True only when the estimate is unambiguous and its inputs were clean.
bool valid
# Why an estimate is not valid, or what it carries (bit mask).
uint32 FLAG_AMBIGUOUS=1        # several stiffnesses explain the measurement equally well
uint32 FLAG_SATURATED=2        # accelerometer clipped inside the window
uint32 FLAG_GAP=4              # samples missing inside the window (sequence/stamp jump)
uint32 FLAG_OUT_OF_RANGE=8     # measurement outside the model table for this configuration
uint32 FLAG_NO_SIGNAL=16       # no vibration line found above the noise
uint32 FLAG_TABLE_STALE=32     # configuration changed, model table still being recomputed
uint32 FLAG_CALIBRATED=64      # grip force from a loaded calibration, not the model mapping
uint32 flags
