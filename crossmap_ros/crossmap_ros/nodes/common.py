"""What the nodes share: QoS per stream, parameters, the one heading conversion, `main` plumbing.

QoS choices (one place, so publishers and subscribers cannot disagree):
- commands (instructions, waypoints): reliable, keep-last 10, volatile; a lost command is a bug.
- panorama: reliable, keep-last 1, transient local. Only the latest panorama matters (depth 1),
  but the map server publishes exactly one per arrival and the navigator waits for it, so a
  best-effort (sensor-data) drop would stall a run until its timeout; transient local lets a
  navigator started after the map server receive the panorama of the robot's current node.
- latched state (map markers, pose, last path): reliable, keep-last 1, transient local.
- services and actions: reliable, keep-last 1000. A keep-last queue that fills drops its oldest
  request without a word: rclpy's default (10) answered 10 of a burst, 100 answered 100 of 200
  describe calls and about 110 of 150 goals. The servers bound their own work and answer the
  excess (speaker: "overloaded ..."; navigator: goal REJECTED), so what reaches them is answered;
  1000 lets a burst that large reach them. Clients need the same depth: a client's own keep-last
  queues (its requests not yet acknowledged, its answers not yet taken) drop on its side.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NoReturn, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from crossmap_ros.nodes.dds import apply_network_default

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

SERVICE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
# The goal, result and cancel services of an action, for its server and its clients.
ACTION_QOS = {f"{name}_service_qos_profile": SERVICE_QOS for name in ("goal", "result", "cancel")}

MAP_FRAME = "map"

P = TypeVar("P", str, int, float, bool)


def declare(node: Node, name: str, default: P, description: str, *, read_only: bool = False,
            limits: tuple[float, float] | None = None) -> P:
    """Declare a parameter and return its value: the default lives here and only here.

    `read_only` for what a node reads once at start (so `ros2 param set` is refused instead of
    silently ignored); `limits` become the descriptor's range, which rclpy checks on every set,
    start-up overrides included. A bad override is a StartupError naming the parameter.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if limits is not None and isinstance(default, float):
        descriptor.floating_point_range = [FloatingPointRange(from_value=limits[0], to_value=limits[1])]
    elif limits is not None and isinstance(default, int) and not isinstance(default, bool):
        descriptor.integer_range = [IntegerRange(from_value=int(limits[0]), to_value=int(limits[1]), step=1)]
    try:
        node.declare_parameter(name, default, descriptor)
    except ParameterException as error:
        raise StartupError(f"{node.get_name()}: parameter {name!r}: {error}") from None
    return node.get_parameter(name).value


def frame_parameter(node: Node, name: str, default: str, description: str) -> str:
    """A read-only frame id parameter; a StartupError for an empty one, one with spaces or a leading
    '/' (tf2 refuses those)."""
    value = declare(node, name, default, description, read_only=True)
    if not value or any(c.isspace() for c in value) or value.startswith("/"):
        raise StartupError(f"{node.get_name()}: parameter {name!r} must be a frame id without spaces or "
                           f"a leading '/' (tf2's rule), got {value!r}")
    return value


def follow_parameters(node: Node, setters: Mapping[str, Callable[[Any], None]]) -> None:
    """Apply run-time changes of these parameters once rclpy has accepted them (range, type).

    Every other declared parameter must be read-only, so a set either takes effect or is refused.
    """
    def apply(parameters: list[Parameter]) -> None:
        for parameter in parameters:
            setter = setters.get(parameter.name)
            if setter is not None:
                setter(parameter.value)
                node.get_logger().info(f"parameter {parameter.name} = {parameter.value!r}")

    node.add_post_set_parameters_callback(apply)


def ros_yaw(r2r_heading: float) -> float:
    """REP 103 yaw (counter-clockwise from +x, in (-pi, pi]) of an R2R heading (clockwise from +y).

    The core (world, model, train) keeps R2R's convention; every ROS interface speaks yaw, and
    this pair of functions is the only place the two meet.
    """
    yaw = math.remainder(math.pi / 2.0 - r2r_heading, 2.0 * math.pi)
    return math.pi if yaw == -math.pi else yaw


def r2r_heading(yaw: float) -> float:
    """R2R heading (clockwise from +y, in [0, 2 pi)) of a REP 103 yaw; the inverse of `ros_yaw`."""
    return (math.pi / 2.0 - yaw) % (2.0 * math.pi)


def precision_problem(precision: str, device: str) -> str:
    """Why `precision` cannot run on `device` ("" when it can), before any model is loaded."""
    from crossmap_ros.model.precision import check_precision

    try:
        check_precision(precision, device)
    except ValueError as error:
        return f"parameter 'precision': {error}"
    return ""


def runtime_problem(runtime: str) -> str:
    """Why the navigator cannot take `runtime` ("" when it can), before any model is loaded."""
    from crossmap_ros.model.inference import check_runtime

    try:
        check_runtime(runtime)
    except ValueError as error:
        return f"parameter 'runtime': {error}"
    return ""


def device_problem(device: str) -> str:
    """Why torch cannot run on `device` ("" when it can): checked before any model is loaded."""
    import torch

    try:
        parsed = torch.device(device)
    except (RuntimeError, ValueError) as error:
        return f"device {device!r} is not a torch device: {error}"
    if parsed.type == "cpu":
        return ""
    if parsed.type != "cuda":
        return f"device {device!r}: only cpu and cuda[:N] are supported"
    if not torch.cuda.is_available():
        return f"device {device!r} is not available: this torch ({torch.__version__}) sees no CUDA GPU"
    if parsed.index is not None and parsed.index >= torch.cuda.device_count():
        return f"device {device!r} is not available: {torch.cuda.device_count()} CUDA device(s)"
    return ""


def spin_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None) -> int:
    """Init rclpy, build the nodes, spin them on one MultiThreadedExecutor until shutdown.

    Returns 0 on a normal shutdown (SIGINT/SIGTERM/ExternalShutdown), 1 when a node failed to start.
    Several threads are needed: the navigator waits on service answers inside its own thread.
    SIGINT and SIGTERM are handled here, not by rclpy: rclpy's handler invalidates the context at
    once, so a node could no longer answer its clients; here the nodes wind down first (see
    `_wind_down`) and the context ends last.
    """
    stop = _StopSignal()
    nodes: list[Node] = []
    executor: MultiThreadedExecutor | None = None
    try:
        apply_network_default()  # loopback-only DDS unless the operator opened it (nodes/dds.py)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        executor = MultiThreadedExecutor(num_threads=4)
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        stop.starting = False
        while not stop.requested.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=_SIGNAL_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as error:
        print(f"[FATAL] {error}", file=sys.stderr)
        return 1
    except Exception:
        # An external rclpy.shutdown() while the executor builds its wait set surfaces as
        # RCLError ("context is invalid"): still a requested shutdown. Anything else is a crash.
        if rclpy.ok():
            raise
    finally:
        stop.starting = False
        if executor is not None:
            _wind_down(executor, nodes)
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    if stop.requested.is_set():
        _exit_at_once(0)
    return 0


def _exit_at_once(code: int) -> NoReturn:
    """End a signalled process now: the nodes are closed and the context is shut down, but Python's
    own finalization (torch, transformers) takes 2 to 3 s on a loaded machine, past the 2 s an
    operator or a launch file waits."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


_SIGNAL_POLL_S = 0.1  # the main thread looks at the stop flag this often (Python runs handlers there)
_WIND_DOWN_S = 1.5  # nodes get this long to end their work and answer; the process exits within 2 s
_ANSWER_GRACE_S = 0.2  # after the last close(): time for results to reach their clients


class _StopSignal:
    """SIGINT/SIGTERM: abort node construction at once, or ask the spin loop to stop."""

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.starting = True
        self._previous = {sig: signal.signal(sig, self._handle) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, _signum: int, _frame: object) -> None:
        self.requested.set()
        if self.starting:
            raise KeyboardInterrupt  # a model may take seconds to load: do not wait for it

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _wind_down(executor: MultiThreadedExecutor, nodes: Sequence[Node]) -> None:
    """Close the nodes (each `close()` ends its blocked work) while the executor still answers.

    A goal ended by the shutdown sends its result from an executor thread, and a client's result
    request may still be waiting to be taken: so spin until every close() has returned, then
    briefly for the answers, all within _WIND_DOWN_S.
    """
    closers = [threading.Thread(target=node.close, name=f"close-{node.get_name()}", daemon=True)
               for node in nodes if callable(getattr(node, "close", None))]
    for closer in closers:
        closer.start()
    deadline = time.monotonic() + _WIND_DOWN_S
    _spin_while(executor, lambda: any(closer.is_alive() for closer in closers), deadline)
    _spin_while(executor, lambda: True, min(deadline, time.monotonic() + _ANSWER_GRACE_S))
    executor.shutdown(timeout_sec=0.0)


def _spin_while(executor: MultiThreadedExecutor, busy: Callable[[], bool], until: float) -> None:
    while busy() and rclpy.ok() and time.monotonic() < until:
        try:
            executor.spin_once(timeout_sec=0.02)
        except Exception:  # the context went away under us: nothing left to answer
            return


class StartupError(RuntimeError):
    """A node cannot run with its parameters (e.g. no world directory); the process exits 1."""
