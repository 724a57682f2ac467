"""Point and path measurement with the pole tip: averaging, paths, durable log (ROS-free)."""
