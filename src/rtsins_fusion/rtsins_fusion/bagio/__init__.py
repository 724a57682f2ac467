"""Bag input and output with rosbags (MCAP by default), independent of rclpy."""
