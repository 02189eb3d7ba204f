rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    move_id: '2'
    recorder: zvshape_ros
  duration:
    nanoseconds: 4488794134
  files:
  - duration:
      nanoseconds: 4488794134
    message_count: 18003
    path: 20261213-214334_proposed.mcap
    starting_time:
      nanoseconds_since_epoch: 1797198214834804481
  message_count: 18003
  relative_file_paths:
  - 20261213-214334_proposed.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797198214834804481
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /zvshape/request
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 20
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: zvshape_interfaces/msg/MoveRequest
      type_description_hash: RIHS01_da2d75ad442c151c232b8ca66036861bcdc6d8b1910bfafc7495c3e8b3c65e9d
  - message_count: 1
    topic_metadata:
      name: /zvshape/planned_trajectory
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 20
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: trajectory_msgs/msg/JointTrajectory
      type_description_hash: RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e
  - message_count: 2
    topic_metadata:
      name: /zvshape/move_event
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 20
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: zvshape_interfaces/msg/MoveEvent
      type_description_hash: RIHS01_deb8f6e693821d20c0b00c26499a445fc5d12dcf4798dd77963a4caf961d97b8
  - message_count: 1
    topic_metadata:
      name: /zvshape/report
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 20
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: zvshape_interfaces/msg/ResidualReport
      type_description_hash: RIHS01_ed10bcee232c11b43d54f41d954233e693ee7d920f8e7685e77d22e5ae4260c2
  - message_count: 4531
    topic_metadata:
      name: /zvshape/setpoint
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 2000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: zvshape_interfaces/msg/Setpoint
      type_description_hash: RIHS01_42ca7045d33c8c3a1e80ecf1e0dd7febc254def13531a8111a26225ef82aff60
  - message_count: 4505
    topic_metadata:
      name: /zvshape/carriage/joint_states
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 2000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 4483
    topic_metadata:
      name: /zvshape/gyro
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 2000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 4478
    topic_metadata:
      name: /zvshape/rig/pendulum_truth
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 2000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 1
    topic_metadata:
      name: /zvshape/rig/move_stats
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 20
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: zvshape_interfaces/msg/RigMoveStats
      type_description_hash: RIHS01_88bdc1527cf3270309caaf1db3f7243cc3426bad373c8fda17bf439cb3cf1b42
  version: 9
