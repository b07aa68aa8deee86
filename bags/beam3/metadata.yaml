rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    configuration: '{"experiment": "beam3", "voltage": 2.0, "setting": 2, "off_balance_mass":
      0.00101, "eccentricity": 0.00211, "stiffness_levels": [250.0, 500.0, 625.0,
      750.0, 1000.0, 1500.0, 3000.0, 4500.0, 6000.0, 7500.0, 9000.0, 10500.0, 12000.0],
      "level_duration": 10.0, "from_rest": true, "sample_rate": 10000.0, "state_rate":
      100.0, "sensor_model": true, "accelerometer_axes": "z", "vibration_axis": "z",
      "range_g": 6.0, "seed": 0, "motor": {"back_emf_constant": 0.00135, "torque_constant":
      0.00135, "viscous_friction": 1.71e-08, "resistance": 11.811023622047244, "rotor_inertia":
      5e-09}}'
    created: '2026-12-13T18:23:09Z'
    experiment: beam3
    generator: ring_sensor_analysis run_experiment
    procedure: 'beam experiment #3: 2.0 V, setting #2, 13 levels x 10 s from rest'
    sensor_model: on
    simulated: 'true'
    source_commit: 6c66ef9
  duration:
    nanoseconds: 130000000000
  files:
  - duration:
      nanoseconds: 130000000000
    message_count: 32500
    path: beam3.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 32500
  relative_file_paths:
  - beam3.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 2600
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
  - message_count: 13000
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
  - message_count: 13000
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
  - message_count: 1300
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
  - message_count: 2600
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
