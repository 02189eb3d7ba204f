rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    move_id: '1797451055444153'
    outcome: finished
    recorder: zvshape_ros
  duration:
    nanoseconds: 5366186584
  files:
  - duration:
      nanoseconds: 5366186584
    message_count: 21481
    path: 20261216-195735_zv.mcap
    starting_time:
      nanoseconds_since_epoch: 1797451055578627478
  message_count: 21481
  relative_file_paths:
  - 20261216-195735_zv.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797451055578627478
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 5368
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
      type_description_hash: RIHS01_2bff923855c4830bce71662c42f8d31669eed8bda72a196967b9c16cb29e4cf3
  - message_count: 5369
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
  - message_count: 5370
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
  - message_count: 5369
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
      name: /zvshape/move_plan
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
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
      type: zvshape_interfaces/msg/MovePlan
      type_description_hash: RIHS01_5e93a7bd10907e01a95935c3e2bb7999505444dad198fb8a615b9040fb5fb2d4
  - message_count: 2
    topic_metadata:
      name: /zvshape/move_event
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 100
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
      type: zvshape_interfaces/msg/MoveEvent
      type_description_hash: RIHS01_8fd9fbe020993dd5e63c6064ee2bd642b3522f59c9e2267a0767e762d00b9214
  - message_count: 1
    topic_metadata:
      name: /zvshape/report
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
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
      type_description_hash: RIHS01_87a99a3745805e38fb79b8eebec7e067f4d1148ba0ceb1253f215e50a316a714
  - message_count: 1
    topic_metadata:
      name: /zvshape/rig/move_stats
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 100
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
      type: zvshape_interfaces/msg/RigMoveStats
      type_description_hash: RIHS01_61914c4c4c5ecbb32d43237d2386a105f0d11d77c024205ac58efc141ab2b383
  version: 9
