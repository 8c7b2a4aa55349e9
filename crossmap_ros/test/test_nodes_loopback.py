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


def _ports_of(process, domain: int, timeout_s: float = 60.0) -> list[tuple[str, int]]:
    """The process's sockets on its domain's RTPS ports, once it has opened them."""
    well_known = range(7400 + 250 * domain, 7400 + 250 * (domain + 1))

    def ports() -> list[tuple[str, int]]:
        return [(address, port) for address, port in _udp_sockets(process.process.pid)
                if port in well_known and not address.startswith("239.")]

    assert wait_until(lambda: bool(ports()), timeout_s), process.log_text()
    return ports()


@pytest.mark.skipif(not Path("/proc/self/net/udp").exists(), reason="needs Linux /proc")
def test_a_node_started_without_any_profile_is_loopback_only_unless_opened(nodes, tiny_world, monkeypatch) -> None:
    """As the README starts the console scripts: no profile in the environment. One switch opens it."""
    from crossmap_ros.nodes.dds import OPEN_SWITCH, PROFILE_VARIABLES

    for name in PROFILE_VARIABLES:
        monkeypatch.delenv(name)
    domain = int(os.environ["ROS_DOMAIN_ID"])
    params = {"world": str(tiny_world), "scan": SCAN, "start_node": "a"}
    closed = nodes.start("map_server", params, namespace="/closed")
    assert all(address == "127.0.0.1" for address, _port in _ports_of(closed, domain)), _udp_sockets(closed.process.pid)
    closed.stop()
    monkeypatch.setenv(OPEN_SWITCH, "1")
    opened = nodes.start("map_server", params, namespace="/opened")
    assert any(address != "127.0.0.1" for address, _port in _ports_of(opened, domain))
    opened.stop()
