"""The pole button: press classification (ROS-free) and the Raspberry Pi GPIO backend."""
