"""What the three nodes share: QoS per stream, typed parameter declaration, and `main` plumbing.

QoS choices (one place, so publishers and subscribers cannot disagree):
- commands (instructions, waypoints): reliable, keep-last 10, volatile; a lost command is a bug.
- panorama: reliable, keep-last 1, transient local. Only the latest panorama matters (depth 1),
  but the map server publishes exactly one per arrival and the navigator waits for it, so a
  best-effort (sensor-data) drop would stall a run until its timeout; transient local lets a
  navigator started after the map server receive the panorama of the robot's current node.
- latched state (map markers, pose, last path): reliable, keep-last 1, transient local.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
PANORAMA_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)

MAP_FRAME = "map"

P = TypeVar("P", str, int, float, bool)


def declare(node: Node, name: str, default: P, description: str) -> P:
    """Declare a parameter with a description and return its value, typed like `default`."""
    node.declare_parameter(name, default, ParameterDescriptor(description=description))
    value = node.get_parameter(name).value
    if isinstance(default, float) and isinstance(value, int):
        return float(value)  # type: ignore[return-value]
    return value


def spin_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None) -> int:
    """Init rclpy, build the nodes, spin them on one MultiThreadedExecutor until shutdown.

    Returns 0 on a normal shutdown (SIGINT/SIGTERM/ExternalShutdown), 1 when a node failed to start.
    Several threads are needed: the navigator waits on service answers inside its own thread.
    """
    rclpy.init(args=args)
    nodes: list[Node] = []
    executor = MultiThreadedExecutor(num_threads=4)
    try:
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as error:
        print(f"[FATAL] {error}", file=sys.stderr)
        return 1
    except Exception:
        # A SIGTERM that shuts the context down while a node is being built or the executor
        # builds its wait set surfaces as RCLError ("context is invalid"), not as
        # ExternalShutdownException: still a requested shutdown. Anything else is a crash.
        if rclpy.ok():
            raise
    finally:
        # Nodes release their blocked callbacks first: the executor's shutdown waits for them.
        for node in nodes:
            close = getattr(node, "close", None)
            if callable(close):
                close()
        executor.shutdown(timeout_sec=2.0)
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


class StartupError(RuntimeError):
    """A node cannot run with its parameters (e.g. no world directory); the process exits 1."""
