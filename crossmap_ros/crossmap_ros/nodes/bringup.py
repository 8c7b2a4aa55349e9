"""bringup: map_server, navigator and speaker in one process on one MultiThreadedExecutor.

For a robot or a quick try without three terminals; the demo and the tests run the nodes as
separate processes instead. Each node takes the parameters it declares from the shared ones, e.g.
`ros2 run crossmap_ros bringup --ros-args -p world:=DIR -p checkpoint:=DIR` (or `-r __ns:=/robot1`).
"""

from __future__ import annotations

from crossmap_ros.nodes.common import spin_nodes
from crossmap_ros.nodes.map_server import MapServer
from crossmap_ros.nodes.navigator import Navigator
from crossmap_ros.nodes.speaker import Speaker


def main(args: list[str] | None = None) -> int:
    """Console script `bringup`."""
    return spin_nodes([MapServer, Navigator, Speaker], args)


if __name__ == "__main__":
    raise SystemExit(main())
