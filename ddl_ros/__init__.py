"""ROS 2 side of ddl_ros (the node, message conversions, bag tools)."""
