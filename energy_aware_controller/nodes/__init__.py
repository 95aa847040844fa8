"""ROS 2 nodes: thin adapters between messages and the ROS-free packages."""
