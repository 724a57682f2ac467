#!/usr/bin/env bash
# Enter ROS 2 Jazzy and the smart pole install space, then run the container's command.
set -e
# shellcheck disable=SC1091
source "/opt/ros/${ROS_DISTRO}/setup.bash"
# shellcheck disable=SC1091
source /opt/smartpole/setup.bash
exec "$@"
