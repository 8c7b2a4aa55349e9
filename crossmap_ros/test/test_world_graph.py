"""Connectivity graphs: reference-simulator edges, shortest paths, writer round trip, errors."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest

from crossmap_ros.world.graph import (
    ConnectivityFormatError,
    NoPathError,
    load_connectivity,
    load_scans,
    write_connectivity,
)

POSITIONS = {"a": (0.0, 0.0, 1.5), "b": (3.0, 4.0, 1.5), "c": (3.0, 0.0, 1.5), "d": (3.0, 0.0, 4.5), "e": (9.0, 9.0, 1.5)}
HEIGHTS = {vp: 1.5 for vp in POSITIONS}
EDGES = [("a", "b"), ("a", "c"), ("c", "b"), ("c", "d")]


def _write(tmp_path: Path) -> Path:
    path = tmp_path / "toy_connectivity.json"
    write_connectivity(path, POSITIONS, HEIGHTS, EDGES, visible=[("a", "e")])
    return path


def test_writer_round_trip(tmp_path: Path) -> None:
    path = _write(tmp_path)
    entries = json.loads(path.read_text())
    for i, entry in enumerate(entries):
        assert entry["unobstructed"][i] is False
        for j in range(len(entries)):
            assert entry["unobstructed"][j] == entries[j]["unobstructed"][i]
            assert entry["visible"][j] == entries[j]["visible"][i]
            assert entry["visible"][j] or not entry["unobstructed"][j]
    g = load_connectivity(path)
    assert g.scan == "toy" and g.nodes == list(POSITIONS)
    assert g.edge_length("a", "b") == pytest.approx(5.0)
    assert g.edge_length("c", "d") == pytest.approx(3.0)
    assert g.height("a") == 1.5 and tuple(g.position("d")) == POSITIONS["d"]
    assert "e" in g.visible["a"] and "a" in g.visible["e"]
    assert sorted(g.neighbors("c")) == ["a", "b", "d"] and g.neighbors("e") == []


def test_shortest_paths_and_relative(tmp_path: Path) -> None:
    g = load_connectivity(_write(tmp_path))
    assert g.distance("a", "b") == pytest.approx(5.0)
    assert g.shortest_path("a", "d") == ["a", "c", "d"]
    assert g.distance("a", "d") == pytest.approx(6.0)
    assert g.path_length(["a", "c", "b"]) == pytest.approx(7.0)
    assert math.isinf(g.distance("a", "e"))
    with pytest.raises(NoPathError, match="no path from a to e"):
        g.shortest_path("a", "e")
    heading, elevation, dist = g.relative("a", "c")
    assert (heading, elevation, dist) == pytest.approx((math.pi / 2, 0.0, 3.0))
    heading, elevation, dist = g.relative("c", "d")
    assert elevation == pytest.approx(math.pi / 2) and dist == pytest.approx(3.0)
    with pytest.raises(KeyError, match="scan toy: unknown viewpoint zz"):
        g.distance("a", "zz")
    with pytest.raises(KeyError, match="no edge between a and d"):
        g.edge_length("a", "d")


def test_excluded_viewpoints_and_one_sided_flags(tmp_path: Path) -> None:
    """As the simulator: one unobstructed flag makes an edge; excluded viewpoints vanish."""
    path = _write(tmp_path)
    entries = json.loads(path.read_text())
    entries[1]["included"] = False  # b
    entries[0]["unobstructed"][4] = True  # a -> e one-sided
    path.write_text(json.dumps(entries))
    g = load_connectivity(path)
    assert "b" not in g and not g.has_edge("a", "b")
    assert g.has_edge("e", "a") and g.distance("c", "e") == pytest.approx(3 + math.hypot(9, 9))


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda e: e[2].pop("height"), r"viewpoint c \(entry 2\): missing field\(s\) \['height'\]"),
        (lambda e: e[1].update(pose=[0] * 12), r"viewpoint b \(entry 1\): field 'pose' must be a list of 16"),
        (lambda e: e[0].update(unobstructed=[False] * 3), r"viewpoint a .*'unobstructed' must be a list of 5 booleans, got 3"),
        (lambda e: e[3].update(included="yes"), r"viewpoint d .*'included' must be true or false"),
        (lambda e: e[4].update(image_id="a"), r"viewpoint a \(entry 4\): duplicate image_id"),
        (lambda e: e[0]["pose"].__setitem__(7, None), r"viewpoint a .*'pose\[7\]' must be a finite number"),
    ],
)
def test_malformed_files_name_viewpoint_and_field(tmp_path: Path, mutate, message: str) -> None:
    path = _write(tmp_path)
    entries = json.loads(path.read_text())
    mutate(entries)
    path.write_text(json.dumps(entries))
    with pytest.raises(ConnectivityFormatError, match=message):
        load_connectivity(path)


def test_not_json_and_missing(tmp_path: Path) -> None:
    path = tmp_path / "x_connectivity.json"
    path.write_text("{")
    with pytest.raises(ConnectivityFormatError, match="x_connectivity.json: not valid JSON"):
        load_connectivity(path)
    with pytest.raises(FileNotFoundError, match="y_connectivity.json"):
        load_scans(tmp_path, ["y"])


def test_load_scans_lists_directory(tmp_path: Path) -> None:
    _write(tmp_path)
    assert list(load_scans(tmp_path)) == ["toy"]
    (tmp_path / "scans.txt").write_text("toy\n\n")
    assert list(load_scans(tmp_path)) == ["toy"]


def test_real_connectivity_counts(shared_data: Path) -> None:
    start = time.perf_counter()
    graphs = load_scans(shared_data / "matterport" / "connectivity")
    elapsed = time.perf_counter() - start
    assert len(graphs) == 90
    assert sum(len(g) for g in graphs.values()) == 10567
    assert sum(g.graph.number_of_edges() for g in graphs.values()) == 21468
    isolated = sum(1 for g in graphs.values() for vp in g.nodes if not g.neighbors(vp))
    assert isolated == 8
    assert elapsed < 20, f"loading 90 scans took {elapsed:.1f} s"
