"""Thin ROS 2 nodes around the ROS-free core: they convert messages and call the core."""
