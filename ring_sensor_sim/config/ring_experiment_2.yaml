# Ring experiment #2 of the thesis (section 2.3.3.1): ring on the index finger, 0.75 V,
# off-balance setting #1 (the larger load, Table 3).
#
# ONE file configures the source (ring_node, or daq_node on the real ring) and the
# estimator: the shared configuration sits under "/**" so both load the same values and
# cannot silently disagree; node sections below hold what only one node uses.
#   ros2 run ring_sensor_sim ring_node --ros-args --params-file ring_experiment_2.yaml
#   ros2 run ring_sensor_estimator estimator_node --ros-args --params-file ring_experiment_2.yaml
# All values SI (REP 103); the normalized force level is a fraction 0..1.
/**:
  ros__parameters:
    voltage: 0.75                   # [V] bench supply
    off_balance_mass: 0.00189          # [kg] m, setting #1 (Table 3)
    eccentricity: 0.00425              # [m] l, setting #1 (Table 3)
    system_mass: 0.0              # [kg] M of Eq. 9; 0 = ring model (Table 1, Eq. 11-12: 18.4 g)
    full_scale_force: 8.0         # [N] grip force at NFL = 1 (section 3.2.3)
    # DC motor (Table 4, with R resolving the Table 4 / Table 5 contradiction:
    # R = 1.5 V / 127 mA = 11.81 ohm reproduces Table 5 and Figures 11-13).
    motor.back_emf_constant: 0.00135   # [V s/rad] Kb
    motor.torque_constant: 0.00135     # [N m/A] Kt = Kb (Eq. 14)
    motor.viscous_friction: 1.71e-08   # [N m s/rad] nu
    motor.resistance: 11.811023622047244  # [ohm] R
    motor.rotor_inertia: 5.0e-09       # [kg m^2] J
/**/ring_node:
  ros__parameters:
    normalized_force_level: 0.0   # [1] relaxed hand; preset ring_grip plays the 10 s grip
    damping_mode: model           # skin damping linear in the force level (1 -> 17 N s/m)
    sensor.vibration_axis: x      # accelerometer x along the vibration (section 2.3.3.1)
/**/estimator_node:
  ros__parameters:
    model: ring                   # invert with the Figure 5 skin/muscle laws
