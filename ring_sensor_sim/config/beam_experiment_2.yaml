# Beam experiment #2 of the thesis (section 2.3.2.1): V = 1.5 V, off-balance setting #1
# (Table 3), brass cantilever whose span sets the stiffness (Eq. 16).
#
# ONE file configures the source (beam_node, or daq_node on the real bench) and the
# estimator: the shared configuration sits under "/**" so both load the same values and
# cannot silently disagree; node sections below hold what only one node uses.
#   ros2 run ring_sensor_sim beam_node --ros-args --params-file beam_experiment_2.yaml
#   ros2 run ring_sensor_estimator estimator_node --ros-args --params-file beam_experiment_2.yaml
# All values SI (REP 103).
/**:
  ros__parameters:
    voltage: 1.5                   # [V] bench supply (HY3005D)
    off_balance_mass: 0.00189          # [kg] m, setting #1 (Table 3)
    eccentricity: 0.00425              # [m] l, setting #1 (Table 3)
    system_mass: 0.0              # [kg] M of Eq. 9; 0 = from the stiffness via Table 6
    # DC motor (Table 4, with R resolving the Table 4 / Table 5 contradiction:
    # R = 1.5 V / 127 mA = 11.81 ohm reproduces Table 5 and Figures 11-13).
    motor.back_emf_constant: 0.00135   # [V s/rad] Kb
    motor.torque_constant: 0.00135     # [N m/A] Kt = Kb (Eq. 14)
    motor.viscous_friction: 1.71e-08   # [N m s/rad] nu
    motor.resistance: 11.811023622047244  # [ohm] R
    motor.rotor_inertia: 5.0e-09       # [kg m^2] J
/**/beam_node:
  ros__parameters:
    stiffness: 250.0              # [N/m] first of the 13 levels; preset beam_levels plays all
    damping_mode: model           # damping from the Figure 19 damping-ratio curve
    sensor.vibration_axis: z      # accelerometer z along the vibration (section 2.3.2)
/**/estimator_node:
  ros__parameters:
    model: beam                   # invert with the beam's stiffness -> mass/damping laws
