"""Procedural houses: walls block edges, Matterport-like spacing, stairs, room-consistent objects."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from crossmap_ros.world.procedural.catalog import CATEGORIES, ROOM_PRIORS, ROOM_TYPES
from crossmap_ros.world.procedural.house import build_house
from crossmap_ros.world.procedural.visibility import crossings

SEEDS = range(12)


@pytest.fixture(scope="module")
def houses():
    return [build_house(f"t{s}", np.random.default_rng([99, s])) for s in SEEDS]


def test_vocabulary_is_rich_enough() -> None:
    assert len(ROOM_TYPES) >= 12 and len(CATEGORIES) >= 30
    kitchen = {p.category for p in ROOM_PRIORS["kitchen"] if p.prob == 1.0}
    assert {"sink", "stove", "refrigerator"} <= kitchen
    assert {"toilet", "sink"} <= {p.category for p in ROOM_PRIORS["bathroom"]}


def test_no_edge_crosses_a_wall(houses) -> None:
    for house in houses:
        for f in range(house.layout.floors):
            same = [(a, b) for a, b in house.edges
                    if house.viewpoints[a].floor == f and house.viewpoints[b].floor == f]
            a, b = np.array(same).T
            hit = crossings(house.positions[a, :2], house.positions[b, :2], house.walls(f))
            assert not hit.any(), f"{house.scan}: edges through walls"


def test_edges_stay_in_a_room_or_pass_a_door(houses) -> None:
    for house in houses:
        door_pairs = {frozenset(d.rooms) for d in house.layout.doors}
        for a, b in house.edges:
            ra, rb = house.viewpoints[a].room, house.viewpoints[b].room
            assert ra == rb or frozenset((ra, rb)) in door_pairs or _stairs(house, ra, rb), house.scan


def _stairs(house, ra: int, rb: int) -> bool:
    rooms = house.layout.rooms
    return rooms[ra].type == rooms[rb].type == "stairs"


def test_connected_with_matterport_like_spacing(houses) -> None:
    lengths, nearest = [], []
    for house in houses:
        assert nx.is_connected(house.graph), house.scan
        lengths += [d["weight"] for *_, d in house.graph.edges(data=True)]
        for f in range(house.layout.floors):
            p = house.positions[[v.floor == f and not v.on_stairs for v in house.viewpoints], :2]
            d = np.linalg.norm(p[:, None] - p[None], axis=2)
            np.fill_diagonal(d, np.inf)
            nearest += list(d.min(axis=1))
    assert 1.5 <= np.mean(lengths) <= 2.5 and max(lengths) <= 4.5
    assert 1.3 <= np.mean(nearest) <= 2.5 and min(nearest) >= 0.4


def test_floors_and_stairs(houses) -> None:
    assert {h.layout.floors for h in houses} <= {1, 2, 3} and max(h.layout.floors for h in houses) > 1
    for house in houses:
        chain = [v for v in house.viewpoints if house.layout.rooms[v.room].type == "stairs"]
        z = [v.position[2] for v in chain]
        assert z == sorted(z) and len(chain) == (3 * house.layout.floors - 2 if house.layout.floors > 1 else 0)
        for p, q in zip(chain[:-1], chain[1:]):
            assert house.graph.has_edge(p.index, q.index)
            assert 0.5 < q.position[2] - p.position[2] < 1.5


def test_objects_follow_room_priors(houses) -> None:
    for house in houses:
        for obj in house.objects:
            room = house.layout.rooms[obj.room]
            assert obj.category in {p.category for p in ROOM_PRIORS[room.type]}
            x0, y0, x1, y1 = room.rect
            assert x0 <= obj.position[0] <= x1 and y0 <= obj.position[1] <= y1


def test_same_seed_same_house() -> None:
    a, b = (build_house("x", np.random.default_rng([5, 1])) for _ in range(2))
    assert a.record() == b.record() and a.edges == b.edges
