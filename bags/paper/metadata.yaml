rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 249990000000
  files:
  - duration:
      nanoseconds: 249990000000
    message_count: 35000
    path: paper.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 35000
  relative_file_paths:
  - paper.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 25000
    topic_metadata:
      name: /vehicle/chassis
      offered_qos_profiles: []
      serialization_format: cdr
      type: friction_msgs/msg/ChassisSignals
      type_description_hash: 
        RIHS01_32f96f0de351a392f617e0707516ed0cb4d985b1e12e46545d4b8bc7778506f6
  - message_count: 5000
    topic_metadata:
      name: /road/surface
      offered_qos_profiles: []
      serialization_format: cdr
      type: friction_msgs/msg/RoadSurfaceMeasurement
      type_description_hash: 
        RIHS01_6678acd285976c85d190d0fc2c466f3ca14ba91e39db7cbc846d0bbe7c5d20fc
  - message_count: 5000
    topic_metadata:
      name: /ground_truth/road
      offered_qos_profiles: []
      serialization_format: cdr
      type: friction_msgs/msg/RoadTruth
      type_description_hash: 
        RIHS01_dbd334e4c8235897078b354a01515309ff0b92921d1f8be69b7dd063473dc23f
  version: 9
