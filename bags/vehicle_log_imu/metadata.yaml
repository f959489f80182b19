rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    ahbm.synthesized: synthesized from the published pulse description of 
      scenario aeb_driver_standard (Östh 2014); not a measurement, with noise, 
      bias and a non-aligned start
    ahbm.truth.bias_mps2: '0.35'
    ahbm.truth.onset_bag_ns: '1718012347996101234'
    ahbm.truth.scenario: aeb_driver_standard
  duration:
    nanoseconds: 4993297299
  files:
  - duration:
      nanoseconds: 4993297299
    message_count: 1250
    path: vehicle_log_imu.mcap
    starting_time:
      nanoseconds_since_epoch: 1718012345682106766
  message_count: 1250
  relative_file_paths:
  - vehicle_log_imu.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1718012345682106766
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1000
    topic_metadata:
      name: /imu/data
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 250
    topic_metadata:
      name: /vehicle/speed_mps
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  version: 9
