"""Repository-wide pytest setup.

Each test session gets its own ROS domain on localhost, so parallel test runs (and a live pole
on the same network) never see each other's topics. Subprocesses inherit the environment.
"""

from __future__ import annotations

import os

os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
