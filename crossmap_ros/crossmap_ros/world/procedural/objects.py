"""Furnishing: objects placed in rooms by the room-type priors of `catalog.ROOM_PRIORS`.

Objects stand against walls (away from doors), in corners or free in the room, so the same
category appears in the same kind of room and at plausible heights for the panorama.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crossmap_ros.world.procedural.catalog import CATEGORY_BY_NAME, ROOM_PRIORS
from crossmap_ros.world.procedural.layout import Door, Layout, Room

DOOR_CLEARANCE = 0.9


@dataclass
class PlacedObject:
    """One object: centre (x, y, z) in metres and footprint (extent along x, along y)."""

    id: int
    category: str
    room: int
    floor: int
    position: tuple[float, float, float]
    size: tuple[float, float]


def furnish(layout: Layout, rng: np.random.Generator) -> list[PlacedObject]:
    """Sample the objects of every room of the house."""
    objects: list[PlacedObject] = []
    for room in layout.rooms:
        doors = [d for d in layout.doors if room.id in d.rooms]
        taken: list[tuple[float, float, float]] = []  # (x, y, radius)
        for prior in ROOM_PRIORS[room.type]:
            if rng.random() >= prior.prob:
                continue
            for _ in range(int(rng.integers(prior.count[0], prior.count[1] + 1))):
                placed = _place(room, prior.category, prior.place, doors, taken, rng)
                if placed is None:
                    continue
                x, y, size = placed
                z = room.floor * layout.floor_height + CATEGORY_BY_NAME[prior.category].height
                objects.append(PlacedObject(len(objects), prior.category, room.id, room.floor,
                                            (round(x, 2), round(y, 2), round(z, 2)), size))
                taken.append((x, y, 0.5 * max(size)))
    return objects


def _place(room: Room, category: str, place: str, doors: list[Door], taken: list[tuple[float, float, float]],
           rng: np.random.Generator) -> tuple[float, float, tuple[float, float]] | None:
    """A free spot for one object in `room`, or None after a few tries."""
    x0, y0, x1, y1 = room.rect
    w, d = CATEGORY_BY_NAME[category].size
    for _ in range(12):
        side = int(rng.integers(4))  # 0 south, 1 north, 2 west, 3 east wall
        rotated = side >= 2
        if category == "car":
            rotated = (x1 - x0) > (y1 - y0)
        fw, fd = (d, w) if rotated else (w, d)  # footprint along x, along y
        if fw > x1 - x0 - 0.2 or fd > y1 - y0 - 0.2:
            fw, fd = min(fw, 0.8 * (x1 - x0)), min(fd, 0.8 * (y1 - y0))
        if place == "centre":
            cx = float(rng.uniform(0.3, 0.7)) * (x1 - x0) + x0
            cy = float(rng.uniform(0.3, 0.7)) * (y1 - y0) + y0
        elif place == "corner":
            cx = x0 + fw / 2 + 0.1 if rng.random() < 0.5 else x1 - fw / 2 - 0.1
            cy = y0 + fd / 2 + 0.1 if rng.random() < 0.5 else y1 - fd / 2 - 0.1
        else:
            along_x = float(rng.uniform(x0 + fw / 2 + 0.1, max(x0 + fw / 2 + 0.1, x1 - fw / 2 - 0.1)))
            along_y = float(rng.uniform(y0 + fd / 2 + 0.1, max(y0 + fd / 2 + 0.1, y1 - fd / 2 - 0.1)))
            cx, cy = {0: (along_x, y0 + fd / 2 + 0.05), 1: (along_x, y1 - fd / 2 - 0.05),
                      2: (x0 + fw / 2 + 0.05, along_y), 3: (x1 - fw / 2 - 0.05, along_y)}[side]
        radius = 0.5 * max(fw, fd)
        if any(np.hypot(cx - dc[0], cy - dc[1]) < DOOR_CLEARANCE + radius * 0.5 for dc in (d_.centre for d_ in doors)):
            continue
        if any(np.hypot(cx - tx, cy - ty) < 0.7 * (radius + tr) for tx, ty, tr in taken):
            continue
        return cx, cy, (round(fw, 2), round(fd, 2))
    return None
