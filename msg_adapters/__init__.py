"""Pure conversions between uav_isac_ros core types and standard ROS 2 messages."""
