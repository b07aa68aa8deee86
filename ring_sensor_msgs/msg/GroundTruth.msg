# What the simulator (or a force transducer and a calibrated rig) knows about the
# mechanical load the motor shakes. Why a custom type: no standard message carries
# stiffness, damping and normalized force level.

# stamp: time these values hold; frame_id: the frame of the vibrating body.
std_msgs/Header header
# Counter of this source, +1 per message.
uint64 sequence

# [N/m] total stiffness K of Eq. 9 (ring: skin + muscle; beam: the beam).
float64 stiffness
# [N/m] skin stiffness (ring only; NaN for the beam).
float64 skin_stiffness
# [N/m] muscle stiffness (ring only; NaN for the beam).
float64 muscle_stiffness
# [N s/m] damping C of Eq. 9.
float64 damping
# [1] damping ratio C / (2 sqrt(K (M + m))), with M the system mass below and m the
# off-balance mass (the model's definition: the whole vibrating mass).
float64 damping_ratio
# [kg] vibrating system mass M of Eq. 9 (everything that vibrates except the off-balance mass).
float64 system_mass
# [1] normalized force level as a fraction, 0 = no grip, 1 = maximum grip (the thesis's
# NFL 0-100 %). NaN for the beam.
float64 normalized_force_level
# [N] grip force (what the load-cell handgrip reads). NaN for the beam.
float64 grip_force
