"""The messages of one fusion output, built the same way by the node and by offline processing.

Imports message classes only (no DDS): ``smartpole-offline`` builds and serializes exactly what
the fusion node publishes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from rtsins_fusion.core.types import FusionOutput
from rtsins_fusion.graph_topics import ODOMETRY_TOPIC, STATUS_TOPIC, TIP_COVARIANCE_TOPIC, TIP_TOPIC
from rtsins_fusion.nodes.conversions import (
    StatusCounters,
    fill_odometry,
    fill_status,
    fill_tip,
    fill_tip_covariance,
)
from rtsins_msgs.msg import FilterStatus


def has_pose(out: FusionOutput) -> bool:
    """True when the output carries a pose (a filter exists, even if not yet aligned)."""
    return bool(np.all(np.isfinite(out.position_m)))


def output_messages(
    out: FusionOutput, settings: dict[str, Any], model: str, counters: StatusCounters
) -> dict[str, Any]:
    """Return ``{topic: message}`` for one output: status always, pose and tip when known.

    Parameters
    ----------
    out : FusionOutput
        One output of the pipeline.
    settings : dict
        The node's parameters (``world_frame_id``, ``body_frame_id``, ``filter_frame_id``).
    model : str
        Observation model in use (for epochs without an update report).
    counters : StatusCounters
        Counters to put into FilterStatus.
    """
    world = settings["world_frame_id"]
    msgs: dict[str, Any] = {}
    if has_pose(out):
        msgs[ODOMETRY_TOPIC] = fill_odometry(Odometry(), out, world, settings["body_frame_id"])
        msgs[TIP_TOPIC] = fill_tip(PointStamped(), out, world)
        msgs[TIP_COVARIANCE_TOPIC] = fill_tip_covariance(PoseWithCovarianceStamped(), out, world)
    msgs[STATUS_TOPIC] = fill_status(FilterStatus(), out, model, settings["filter_frame_id"],
                                     counters)
    return msgs
