rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    configuration: '{"experiment": "ring1", "voltage": 0.75, "setting": 2, "off_balance_mass":
      0.00101, "eccentricity": 0.00211, "system_mass": 0.018387, "preroll": 2.0, "grip":
      "NFL 0 -> 1 linear over 4 s, hold 2 s, 1 -> 0 over 4 s", "sample_rate": 10000.0,
      "state_rate": 100.0, "sensor_model": true, "accelerometer_axes": "x", "vibration_axis":
      "x", "range_g": 6.0, "seed": 100, "full_scale_force": 8.0, "motor": {"back_emf_constant":
      0.00135, "torque_constant": 0.00135, "viscous_friction": 1.71e-08, "resistance":
      11.811023622047244, "rotor_inertia": 5e-09}}'
    created: '2026-12-13T18:23:12Z'
    experiment: ring1
    generator: ring_sensor_analysis run_experiment
    procedure: 'ring experiment #1: 0.75 V, setting #2, 2 s relaxed + 10 s grip'
    sensor_model: on
    simulated: 'true'
    source_commit: 6c66ef9
  duration:
    nanoseconds: 12000000000
  files:
  - duration:
      nanoseconds: 12000000000
    message_count: 4200
    path: ring1.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 4200
  relative_file_paths:
  - ring1.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 240
    topic_metadata:
      name: /accel
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: ring_sensor_msgs/msg/AccelChunk
      type_description_hash: 
        RIHS01_de61999413eb0ef2eee8f4c3c8cf1b1df053b0c652944deaa44dd12cee3a5386
  - message_count: 1200
    topic_metadata:
      name: /motor_state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: best_effort
      serialization_format: cdr
      type: ring_sensor_msgs/msg/MotorState
      type_description_hash: 
        RIHS01_17e44629134b0b41ab6db4b3b4523516eb5d517137ac2d1e25c7493437888b3e
  - message_count: 1200
    topic_metadata:
      name: /ground_truth
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: ring_sensor_msgs/msg/GroundTruth
      type_description_hash: 
        RIHS01_e2c6ea16f63367a6cb15502dce001f46387bab1847f8a23d41a1a05faccd0647
  - message_count: 1200
    topic_metadata:
      name: /handgrip/wrench
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/WrenchStamped
      type_description_hash: 
        RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
  - message_count: 120
    topic_metadata:
      name: /schedule_progress
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: ring_sensor_msgs/msg/ScheduleProgress
      type_description_hash: 
        RIHS01_7bbd803f117684c286ca6bb5bf0bd276d48c56397aa9aba226d4e69ff9cfd477
  - message_count: 240
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  version: 9
