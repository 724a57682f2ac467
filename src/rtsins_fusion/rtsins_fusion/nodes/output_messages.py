"""The messages of one fusion output, built the same way by the node and by offline processing.

Imports message classes only (no DDS). The fusion node publishes :func:`output_messages`;
``smartpole-offline`` writes :func:`output_records`, the same values serialized directly
(byte-identical, tested).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from rtsins_fusion.bagio.cdr import CdrWriter
from rtsins_fusion.core.frames import l_to_enu
from rtsins_fusion.core.types import FusionOutput
from rtsins_fusion.graph_topics import ODOMETRY_TOPIC, STATUS_TOPIC, TIP_COVARIANCE_TOPIC, TIP_TOPIC
from rtsins_fusion.nodes.conversions import (
    StatusCounters,
    _u32,
    fill_odometry,
    fill_status,
    fill_tip,
    fill_tip_covariance,
    pose_covariance_enu,
    quaternion_enu_flu_xyzw,
    s_to_ns,
    tip_pose_covariance_enu,
    twist_flu,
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


def output_records(
    out: FusionOutput, settings: dict[str, Any], model: str, counters: StatusCounters
) -> dict[str, bytes]:
    """Return ``{topic: CDR bytes}`` of :func:`output_messages`, without message objects.

    The values come from the same conversion functions as the fusion node's messages, in the
    same field order, so the bytes equal the serialization of :func:`output_messages` (tested
    against rosbags' serializer). Used by ``smartpole-offline``, where building message
    objects would cost more than the filter.

    Parameters
    ----------
    out, settings, model, counters
        As for :func:`output_messages`.
    """
    t_ns = s_to_ns(out.t_s)
    world = settings["world_frame_id"]
    records: dict[str, bytes] = {}
    if has_pose(out):
        position = l_to_enu(out.position_m).tolist()
        quaternion = quaternion_enu_flu_xyzw(out.quaternion_wxyz)
        tip = l_to_enu(out.tip_m).tolist()
        v, twist_cov = twist_flu(out)
        w = CdrWriter()
        w.header(t_ns, world)
        w.string(settings["body_frame_id"])
        w.float64(*position, *quaternion)
        w.float64_array(pose_covariance_enu(out))
        w.float64(*v.tolist(), 0.0, 0.0, 0.0)
        w.float64_array(twist_cov)
        records[ODOMETRY_TOPIC] = w.getvalue()
        w = CdrWriter()
        w.header(t_ns, world)
        w.float64(*tip)
        records[TIP_TOPIC] = w.getvalue()
        w = CdrWriter()
        w.header(t_ns, world)
        w.float64(*tip, *quaternion)
        w.float64_array(tip_pose_covariance_enu(out))
        records[TIP_COVARIANCE_TOPIC] = w.getvalue()
    records[STATUS_TOPIC] = status_record(out, model, settings["filter_frame_id"], counters,
                                          t_ns)
    return records


def status_record(out: FusionOutput, model: str, frame: str, counters: StatusCounters,
                  t_ns: int) -> bytes:
    """CDR of the ``rtsins_msgs/FilterStatus`` that :func:`fill_status` fills."""
    w = CdrWriter()
    w.header(t_ns, frame)
    w.string(str(out.phase))
    w.boolean(bool(out.ready))
    report = out.update
    if report is not None:
        w.string(str(report.model))
        w.string_sequence([str(n) for n in report.names])
        w.float64_sequence([float(v) for v in report.innovation])
        w.float64_sequence([float(v) for v in report.innovation_sigma])
        w.float64_sequence([float(v) for v in report.w_test])
        w.float64(float(report.w_threshold), float(report.lom_statistic),
                  float(report.lom_threshold))
        w.boolean(bool(report.lom_rejected))
        w.bool_sequence([bool(v) for v in report.rejected])
    else:
        w.string(model)
        for _ in range(4):  # observation_names, innovation, innovation_sigma, w_test
            w.uint32(0)
        w.float64(math.nan, math.nan, math.nan)
        w.boolean(False)
        w.uint32(0)  # rejected
    for n in (counters.imu_samples, counters.updates, counters.rejected_observations,
              counters.rejected_inputs):
        w.uint32(_u32(n))
    return w.getvalue()
