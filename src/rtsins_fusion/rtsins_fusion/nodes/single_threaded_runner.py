"""Run a node on rclpy's classic SingleThreadedExecutor (button and measurement nodes).

``node_runner.run_node`` picks the experimental EventsExecutor for the fusion's 400 Hz input
order. The button and measurement nodes have little traffic but need what the classic
executor does reliably: a coroutine service callback (the static point waits for its window)
that resumes while subscriptions keep being served. Under the EventsExecutor their graph tests
lost button input and stalled the point service, so they run here instead.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def run_single_threaded(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create a node, spin it until Ctrl-C/SIGTERM, call its ``close()`` (if any), destroy it.

    Parameters
    ----------
    make_node : callable
        Builds the node (after ``rclpy.init``); a ValueError is a clear start-up error.
    args : list of str, optional
        Command line (default ``sys.argv``), ROS arguments included.

    Returns
    -------
    int
        0 after a requested stop, 1 when the node could not be created.
    """
    rclpy.init(args=sys.argv if args is None else args)
    node: Node | None = None
    code = 0
    try:
        try:
            node = make_node()
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            code = 1
        if node is not None:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
