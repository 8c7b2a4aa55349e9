"""The Fast DDS profile keeps a node's DDS receiving sockets on 127.0.0.1 (config/fastdds_localhost.xml).

Without it Fast DDS binds its well-known discovery and data ports on 0.0.0.0, where a participant
on another machine that names them as static peers reaches the nodes.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test_nodes_support import SCAN, client, nodes, tiny_world, wait_until  # noqa: E402,F401

from conftest import LOOPBACK_PROFILE  # noqa: E402


def _udp_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every IPv4 UDP socket the process holds, read from /proc."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    sockets = []
    for line in Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            address, port = fields[1].split(":")
            octets = bytes.fromhex(address)[::-1]  # little-endian hex
            sockets.append((".".join(str(b) for b in octets), int(port, 16)))
    return sockets


def test_the_profile_is_set_for_every_process_of_the_tests() -> None:
    assert Path(LOOPBACK_PROFILE).is_file()
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] == LOOPBACK_PROFILE


@pytest.mark.skipif(not Path("/proc/self/net/udp").exists(), reason="needs Linux /proc")
def test_a_node_receives_on_loopback_only(nodes, tiny_world, client) -> None:
    process = nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a"})
    assert client.adjacent_edges("", timeout_s=60).success, process.log_text()
    domain = int(os.environ["ROS_DOMAIN_ID"])
    well_known = range(7400 + 250 * domain, 7400 + 250 * (domain + 1))  # RTPS discovery and data ports
    sockets = _udp_sockets(process.process.pid)
    assert any(port in well_known for _address, port in sockets), sockets
    exposed = [(address, port) for address, port in sockets if port in well_known and address != "127.0.0.1"
               and not address.startswith("239.")]
    assert not exposed, f"DDS ports open beyond loopback: {exposed}"
