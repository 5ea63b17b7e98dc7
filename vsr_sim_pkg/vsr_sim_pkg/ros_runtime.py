"""The one spin loop every node's ``main()`` uses (rclpy imported only here, at call time).

``rclpy.experimental.EventsExecutor`` hangs (99 % CPU, deaf to signals) when spun without a
timeout (ROS2-NOTES.md), so every spin has one; SIGINT/SIGTERM end the loop cleanly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def spin_node(make_node: Callable[[], Any], args: list[str] | None = None) -> None:
    """Initialise rclpy, build the node with ``make_node``, spin until shutdown, clean up."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

    try:
        rclpy.init(args=args)
        node = make_node()
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _impl.RCLError:
        if rclpy.ok():  # a real error; otherwise SIGINT/SIGTERM came while the node was built
            raise
    finally:
        rclpy.try_shutdown()
